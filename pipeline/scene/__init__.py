"""Scene input: the YAML scene file validated once into typed specs, its meshes loaded, camera trajectories.

The scene file (YAML) -> :class:`Scene` (:func:`load_scene`): meshes in the world, lights, camera,
trajectory spec, depth camera, noise.

Everything a user can get wrong is checked here, at load, and raised as one
:class:`pipeline.errors.CamloopError` line naming the file and the key path::

    scene.yaml: camera.fx: must be > 0, got -3
    scene.yaml: meshes[1].path: file not found: /abs/x.obj
    scene.yaml: trajectory.keyframes[0].look_at: equals position [1, 0, 0]
    scene.yaml: camra: unknown key (did you mean 'camera'?)

Unknown keys are errors at every level (a typo never passes silently), and so are duplicate keys.
The file must be a regular file of at most 8 MiB with at most 500 000 YAML nodes (an alias counts as
the nodes it repeats) nested at most 32 deep (:mod:`pipeline.scene.yaml_io`). Positions, offsets and
lengths are within +-1e15 (metres). Every file a mesh refers to must be there and every texture must
decode, unless the scene is loaded with ``allow_missing_textures`` (``--allow-missing-textures``).
YAML 1.1 reads ``1e308`` (no dot, unsigned exponent) as text: write ``1.0e+308``.

Keys (``*`` = required)
-----------------------
``meshes`` * : list (>= 1) of
    ``path`` *   a file trimesh loads (.glb .gltf .obj .ply .stl .off ...), relative to the scene
                 file; remote URLs (``http://``, ``s3://``, ``file://`` ...) are refused, and with
                 ``load_scene(..., root=DIR)`` the resolved path (symlinks followed) must lie in DIR.
    ``name``     default: the file stem (made unique with ``_1``, ``_2`` ...).
    ``scale``    float or ``[sx, sy, sz]`` (> 0), applied in the (Z-up) mesh frame. Default 1.
    ``pose``     ``{translation: [x, y, z], rotation_wxyz: [w, x, y, z]}`` = ``T_world_mesh``;
                 the quaternion must be unit to 1e-6. Default identity.
    ``up``       ``y`` or ``z``: the file's up axis (see "Up axis" in :mod:`pipeline.scene.loader`).
    ``color``    ``[r, g, b(, a)]`` in [0, 1] (sRGB, like vertex colours): the colour of the
                 parts of the mesh that have no texture image and no vertex colours.
``camera`` * : ``width``, ``height`` (1..16384, at most 8192 x 8192 pixels in all:
    :data:`pipeline.checks.MAX_PIXELS`), ``fx`` (> 0), ``fy`` (default fx), ``cx``, ``cy``
    (default centred, ``(W - 1) / 2``), ``skew`` (default 0), ``distortion`` (OpenCV
    ``[k1, k2, p1, p2[, k3[, k4, k5, k6]]]``, optional; it must not fold the image: the distortion
    map must be monotonic over it, :func:`pipeline.render.lens.check_distortion_folds`)
    -> :class:`pipeline.geometry.camera.Intrinsics`.
``trajectory`` * : the camera path; ``type`` keyframes (default) | orbit |
    sphere | random_rotation. Common: ``frames`` (1..100000, default 60), ``fps`` (> 0, default
    30), ``t0`` (default 0), ``up`` (non-zero, default [0, 0, 1]). keyframes: ``keyframes`` *
    (>= 1 of ``{position *, look_at | rotation_wxyz}``), ``path`` (linear | catmull_rom, default
    catmull_rom), ``alpha`` ([0, 1], default 0.5), ``constant_speed`` (default false). orbit: ``radius`` *
    (> 0), ``center`` (default origin), ``height`` (0.5), ``turns`` (1), ``start_angle_deg`` (0),
    ``look_at`` (default the centre). sphere: ``radius_min`` *, ``radius_max`` * (0 < min <= max),
    ``center`` (origin), ``min_elevation_deg``, ``max_elevation_deg`` (-90 <= min <= max <= 90,
    default -90 and 90), ``radius_distribution`` (volume | uniform, default volume).
    random_rotation: ``position`` (default origin). -> a trajectory spec (:class:`KeyframesTrajectory`,
    :class:`OrbitTrajectory`, :class:`SphereTrajectory`, :class:`RandomRotationTrajectory`), every
    default filled in; :func:`trajectory_from_spec` turns it into poses.
``lights`` : list of ``{type * (directional | point | spot), color [r, g, b] in [0, 1]
    (default white), intensity (> 0; default 3 for directional, 10 for point/spot), frame
    (world | camera; default world), position, direction | look_at, inner_cone_deg,
    outer_cone_deg (spot; 0 <= inner < outer <= 90, default 0 and 45), range (point/spot, > 0),
    name}``. Directional lights need ``direction`` (or ``position`` + ``look_at``); point lights
    need ``position``; spot lights need ``position`` and ``direction`` or ``look_at``. A light with
    ``frame: camera`` is attached to the camera: its position and direction are in the camera
    frame (OpenCV axes: +X right, +Y down, +Z forward) and it moves with the camera.
    Without ``lights`` the scene gets :func:`default_lights` (a camera headlight and three
    directional lights from different sides), so no frame is black; ``lights: []`` means none.
``ambient`` : ``[r, g, b]`` in [0, 1], default ``[0.3, 0.3, 0.3]``.
``background`` : ``[r, g, b(, a)]`` in [0, 1], default black ``[0, 0, 0, 1]``.
``depth_sensor`` : a depth camera beside the colour camera -> ``Scene.depth_rig`` (a
    :class:`pipeline.geometry.rig.DepthRig`) and ``Scene.depth_sensor`` (:class:`DepthSensorSpec`:
    preset, hole filling). ``preset``
    (kinect_v1 | realsense_d435, :data:`pipeline.scene.presets.DEPTH_SENSOR_PRESETS`) fills every key;
    keys given override it (``width``/``height`` alone rescale the preset's intrinsics exactly).
    ``width`` *, ``height`` *, ``fx`` *, ``fy``, ``cx``, ``cy``, ``skew``, ``distortion`` as in
    ``camera``; ``T_color_depth``: the depth camera's pose in the colour camera frame
    (``p_color = T_color_depth p_depth``), ``{translation: [x, y, z], rotation_wxyz: [w, x, y, z]}``
    or a 4x4 matrix that must be rigid; default identity. ``hole_filling``: ``{mode: farthest |
    nearest, size: 3 (odd, 3..15), iterations: 1 (1..10)}``, applied to the aligned depth; default off.
``noise`` : depth noise models (:mod:`pipeline.render.noise`), each optional; ``preset`` (kinect_v1 |
    realsense_d435, :data:`pipeline.scene.presets.NOISE_PRESETS`) turns on its models, a model given
    as a mapping overrides the preset's keys and ``false`` turns a model off. ``seed`` (>= 0;
    default the job's ``--seed``). Models and keys
    (numbers >= 0): ``lateral {a_px *, b_px, edge_ratio (> 0)}``, ``axial {a *, b *, z0, c}``,
    ``quantization {baseline * (> 0), subpixel * (> 0), focal (> 0; default the depth sensor's fx)}``,
    ``grazing {max_angle_deg * in (0, 90]}``, ``range {min, max (> min)}``, ``dark {threshold * in [0, 1]}``.
    -> :class:`NoiseSpec` with the preset expanded (``Scene.noise``; ``NoiseSpec()`` without the section).
``outputs`` : the optional ground-truth channels to write beside colour and depth: a list of
    ``normal`` (geometric normals), ``normal_shading`` (interpolated vertex normals), ``flow`` (forward
    and backward optical flow with validity masks), ``flow_forward``, ``flow_backward``; default none
    (``camloop render --outputs`` overrides it). -> ``Scene.outputs``, the channel tuple
    (:mod:`pipeline.formats.channels`, docs/CONVENTIONS.md "Ground-truth channels").
``stereo`` : ``{baseline * (> 0, metres along the colour camera's +x)}``: a right camera and the
    disparity; ``camera.exposure`` (seconds >= 0, default 0), ``camera.exposure_samples`` (1 .. 256,
    default 8): motion blur; ``camera.rolling_shutter {readout * (>= 0 s), rows_per_band (>= 1, default 4)}``.
    -> ``Scene.capture`` (:mod:`pipeline.scene.schema_capture`,
    docs/CONVENTIONS.md "Stereo, motion blur and rolling shutter").
``description`` : free text.

Meshes and their up axis: :mod:`pipeline.scene.loader`. Modules: ``yaml_io`` (reading the YAML, its
limits), ``schema`` (the checks and the one defaults table; its value types in ``schema_types``, its
``outputs:`` type in ``schema_outputs``, the capture keys in ``schema_capture``), ``schema_errors`` (their
wording), ``specs`` (the typed sections), ``presets``, ``loader``, ``mesh_files`` (the files a mesh refers to,
texture checks),
``trajectory`` (pose samplers), ``targets`` (the checkerboard calibration target and its scene).
"""
from pipeline.scene.loader import Scene, SceneMesh, load_scene
from pipeline.scene.schema import validate_noise, validate_trajectory
from pipeline.scene.specs import (
    NOISE_MODELS,
    TRAJECTORY_TYPES,
    AxialNoise,
    DarkDropout,
    DepthSensorSpec,
    GrazingDropout,
    HoleFilling,
    Keyframe,
    KeyframesTrajectory,
    LateralNoise,
    NoiseSpec,
    OrbitTrajectory,
    QuantizationNoise,
    RandomRotationTrajectory,
    RangeDropout,
    SceneLight,
    SphereTrajectory,
    TrajectorySpec,
    default_lights,
)
from pipeline.scene.trajectory import Trajectory, trajectory_from_spec

__all__ = [
    "load_scene",
    "Scene",
    "SceneMesh",
    "SceneLight",
    "default_lights",
    "validate_trajectory",
    "validate_noise",
    "Trajectory",
    "trajectory_from_spec",
    "TrajectorySpec",
    "TRAJECTORY_TYPES",
    "Keyframe",
    "KeyframesTrajectory",
    "OrbitTrajectory",
    "SphereTrajectory",
    "RandomRotationTrajectory",
    "DepthSensorSpec",
    "HoleFilling",
    "NoiseSpec",
    "NOISE_MODELS",
    "LateralNoise",
    "AxialNoise",
    "QuantizationNoise",
    "GrazingDropout",
    "RangeDropout",
    "DarkDropout",
]
