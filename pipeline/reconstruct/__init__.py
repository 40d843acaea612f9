"""Back-projection, fused point clouds, voxel grids, TSDF meshes and their evaluation.

The folder is the table of contents, in the order data flows:

    backproject   depth (+ colour) -> camera / world points through the cached per-pixel rays
    voxels        the voxel lattice, voxel-downsampled clouds, normals, occupancy + free space grids
    tsdf          KinectFusion-style TSDF fusion (dense or block-sparse) and marching-cubes meshes
    evaluate      accuracy / completeness / Chamfer / F-score against the source scene, re-rendered
                  depth, error pictures
    options       ``ReconstructOptions``: what ``camloop reconstruct`` does, validated once
    plan          the job's checks and memory sizing, before anything is written
    scoring       the job's evaluation step: every product against the source scene
    metrics       the job's figures as dataclasses and their one serialisation (metrics.json)
    job           ``camloop reconstruct``: a sequence folder -> SEQ_DIR/reconstruction/
"""
from __future__ import annotations

from .backproject import BackProjection, backproject_depth, backproject_frames, camera_centres
from .evaluate import (
    PointErrors,
    SurfaceDistance,
    error_picture,
    reconstruction_metrics,
    rerender_depth_figures,
    sample_surface,
    visible_from_frames,
)
from .options import ReconstructOptions
from .tsdf import DEFAULT_TRUNCATION_VOXELS, TSDFVolume, blocks_near_points
from .voxels import (
    PointAccumulator,
    VoxelGrid,
    carve_free_space,
    estimate_normals,
    load_voxels,
    occupancy_from_points,
    save_voxels,
    voxel_cubes_mesh,
    voxel_downsample,
)

__all__ = [
    "BackProjection", "backproject_depth", "backproject_frames", "camera_centres",
    "PointAccumulator", "VoxelGrid", "carve_free_space", "estimate_normals", "load_voxels",
    "occupancy_from_points", "save_voxels", "voxel_cubes_mesh", "voxel_downsample",
    "DEFAULT_TRUNCATION_VOXELS", "TSDFVolume", "blocks_near_points",
    "PointErrors", "SurfaceDistance", "error_picture", "reconstruction_metrics", "rerender_depth_figures",
    "sample_surface", "visible_from_frames",
    "ReconstructOptions",
]
