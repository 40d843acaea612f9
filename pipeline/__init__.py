"""camloop: synthetic RGB-D sequences with exact ground truth.

The subpackages read like the pipeline (data flows one way, top to bottom):

    geometry/     rotations, SE(3)/Sim(3) transforms, pinhole camera + distortion, convention adapters
    formats/      the files other tools read: TUM RGB-D, nerfstudio, camera.json, manifest, PLY, video
    scene/        YAML scene file -> validated Scene; camera trajectories
    render/       pyrender + OSMesa frames, lens resampling, depth rig, noise; the render job
    compare/      projected vs rendered pixels (checks a sequence on disk)
    reconstruct/  back-projection, voxels, TSDF fusion, evaluation
    cli/          `camloop` / `python -m pipeline`

Conventions (OpenCV camera axes, +Z-up world, wxyz quaternions, pixel centres at integers,
``T_a_b`` naming, the files on disk) are those of docs/CONVENTIONS.md; docs/ARCHITECTURE.md has the
module map and the data flow.
"""

__version__ = "0.1.0"
