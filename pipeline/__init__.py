"""camloop: synthetic RGB-D sequences with exact ground truth.

The package reads like the pipeline (data flows one way, top to bottom):

    rotations, transforms   SO(3) / SE(3) / Sim(3) maths (pure numpy)
    camera                  pinhole intrinsics, distortion, project / unproject, look_at, OpenGL adapter
    scene                   YAML scene file -> meshes, lights, camera, trajectory spec
    trajectory              pose samplers and slerped camera paths
    render                  pyrender + OSMesa: colour and z-depth per pose
    rgbd                    depth sensor rig, depth-to-colour alignment, depth noise
    formats/                TUM RGB-D, nerfstudio, camera.json, manifest, PLY, video (the edges)
    compare                 projected vs rendered pixels (checks a sequence on disk)
    reconstruct             back-projection, voxels, TSDF fusion, evaluation
    cli                     `camloop` / `python -m pipeline`

Conventions (OpenCV camera axes, +Z-up world, wxyz quaternions, pixel centres at integers,
``T_a_b`` naming) are those of docs/CONVENTIONS.md; docs/ARCHITECTURE.md lists the API.
"""

__version__ = "0.1.0"
