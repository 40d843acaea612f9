"""The edges of the pipeline: files other tools read (TUM RGB-D, nerfstudio, instant-ngp, Replica, PNG, video).

    io          atomic writes, deterministic PNG, 16-bit depth PNG (depth_scale 5000), sha256
    tum         groundtruth.txt, rgb.txt / depth.txt, associations.txt, associate.py matching
    nerfstudio  transforms.json (OpenGL camera axes, corner-origin principal point), splatfacto's point cloud
    replica     the Replica-style export of a sequence (NICE-SLAM, SplaTAM)
    sequence    the RGB-D sequence folder of docs/CONVENTIONS.md: SequenceWriter, read_sequence
    channels    the optional ground-truth channels: normal PNGs, Middlebury .flo flow, validity masks
    versions    the package versions a manifest records (and a Ray cluster must share)
    stereo      the stereo pair: right/ folders, KITTI disparity PNGs, camera.json stereo
    ply         point clouds and meshes as PLY
    video       fly-through mp4 / GIF: colour beside colour-mapped depth

Import the submodule you need (``from pipeline.formats.sequence import read_sequence``); video
imports matplotlib and imageio only when it writes.
"""
from __future__ import annotations
