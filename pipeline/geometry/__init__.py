"""Geometry (pure numpy; conventions in docs/CONVENTIONS.md).

    quaternions   Hamilton unit quaternions (w, x, y, z): algebra, rotation vectors, lerp / nlerp / slerp
    rotations     SO(3) matrices: checks, hat / vee, conversions, exp / log, left Jacobians, nearest rotation
    euler         Euler angles, all 24 sequences (scipy's names), GimbalLockWarning
    transforms    SE(3) / Sim(3): build, compose, invert, apply, exp / log, interpolate
    distortion    OpenCV's Brown-Conrady lens model and its Newton inverse
    camera        pinhole Intrinsics, project / unproject, pixel_grid, look_at
    image         maps of the image plane: rotation about the image centre
    conventions   the OpenGL flip, pyrender / nerfstudio adapters, the per-pixel ray table
    rig           DepthRig: a colour and a depth camera mounted together

The public functions of every module are also importable from here, e.g.
``from pipeline.geometry import slerp, project, Intrinsics``.
"""
from pipeline.geometry import camera, conventions, distortion, euler, image, quaternions, rig, rotations, transforms
from pipeline.geometry.camera import *  # noqa: F403
from pipeline.geometry.conventions import *  # noqa: F403
from pipeline.geometry.distortion import *  # noqa: F403
from pipeline.geometry.euler import *  # noqa: F403
from pipeline.geometry.image import *  # noqa: F403
from pipeline.geometry.quaternions import *  # noqa: F403
from pipeline.geometry.rig import *  # noqa: F403
from pipeline.geometry.rotations import *  # noqa: F403
from pipeline.geometry.transforms import *  # noqa: F403

__all__ = [
    name
    for module in (quaternions, rotations, euler, transforms, distortion, camera, image, conventions, rig)
    for name in module.__all__
]
