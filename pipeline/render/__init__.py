"""Rendering: pyrender + OSMesa frames, lens resampling, the depth-sensor rig and noise, the ground-truth
channels (face-ID pass, normals, optical flow), the stereo pair, motion blur and rolling shutter
(stereo, exposure, capture), the render job."""
