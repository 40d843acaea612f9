"""The RGB-D rig: a colour camera and a depth camera rigidly mounted together (the one rig type).

Frames (docs/CONVENTIONS.md): ``T_color_depth`` maps depth-camera points into the colour camera frame
(``p_color = T_color_depth p_depth``); with the colour camera at ``T_world_cam``, the depth camera is at
``T_world_depth = T_world_cam @ T_color_depth``.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from pipeline.geometry.camera import Intrinsics
from pipeline.geometry.transforms import check_rigid_transform

__all__ = ["DepthRig"]


@dataclass(frozen=True, eq=False)
class DepthRig:
    """A colour camera and a depth camera rigidly mounted together.

    Attributes
    ----------
    color, depth : Intrinsics
        The two cameras.
    T_color_depth : (4, 4) float64, read-only
        Rigid; ``p_color = T_color_depth p_depth``.
    """

    color: Intrinsics
    depth: Intrinsics
    T_color_depth: np.ndarray

    def __post_init__(self) -> None:
        for name in ("color", "depth"):
            value = getattr(self, name)
            if not isinstance(value, Intrinsics):
                raise ValueError(f"{name}: must be an Intrinsics, got {type(value).__name__}")
        T = check_rigid_transform(np.array(self.T_color_depth, dtype=np.float64), "T_color_depth")
        if T.shape != (4, 4):
            raise ValueError(f"T_color_depth: must have shape (4, 4), got shape {T.shape}")
        T.setflags(write=False)
        object.__setattr__(self, "T_color_depth", T)

    def with_color(self, color: Intrinsics) -> DepthRig:
        """The same rig with another colour camera (e.g. resized by ``--width``)."""
        return dataclasses.replace(self, color=color)

    def T_world_depth(self, T_world_cam: Any) -> np.ndarray:
        """Depth camera pose(s) ``T_world_cam @ T_color_depth``: (4, 4) or (N, 4, 4)."""
        return check_rigid_transform(T_world_cam, "T_world_cam") @ self.T_color_depth
