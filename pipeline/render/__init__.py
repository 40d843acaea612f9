"""Rendering: pyrender + OSMesa frames, lens resampling, the depth-sensor rig and noise, the render job."""
