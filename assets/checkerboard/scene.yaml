# camloop calibration target: a 9 x 6 checkerboard (30 mm squares) seen from ten views (written by
# assets/make_checkerboard.py; rerun it rather than editing by hand). World +Z up, metres; the board
# frame is pipeline.scene.targets' (first inner corner at the origin, +X along a row, +Y down, +Z
# into the board): pose = T_world_board, -90 degrees about X stands it upright.
description: "Checkerboard 9 x 6 inner corners, 30 mm squares, ten views for cv2.calibrateCamera"
meshes:
  - {path: board.glb, name: board,
     pose: {translation: [-0.12, 0.0, 1.075], rotation_wxyz: [0.707106781, -0.707106781, 0, 0]}}
camera: {width: 640, height: 480, fx: 525.0, fy: 525.0, cx: 319.5, cy: 239.5}
trajectory:
  type: keyframes
  frames: 10
  fps: 30.0
  path: linear
  keyframes:
    - {position: [0.000000, -0.550000, 1.000000], rotation_wxyz: [0.705787885, -0.705787885, 0.043167836, 0.043167836]}
    - {position: [-0.300000, -0.519615, 1.000000], rotation_wxyz: [0.662327257, -0.697409237, 0.116706281, -0.247634014]}
    - {position: [0.300000, -0.519615, 1.000000], rotation_wxyz: [0.657904572, -0.699339824, -0.104517037, 0.259155503]}
    - {position: [0.000000, -0.543785, 0.746429], rotation_wxyz: [0.841336987, -0.535990774, -0.037480126, -0.058832013]}
    - {position: [0.000000, -0.543785, 1.253571], rotation_wxyz: [0.535255021, -0.840182087, 0.073506408, 0.046828746]}
    - {position: [-0.258135, -0.553573, 0.777687], rotation_wxyz: [0.776821261, -0.569889404, 0.064930696, -0.259920758]}
    - {position: [0.258135, -0.553573, 1.222313], rotation_wxyz: [0.548513874, -0.811180113, -0.114003930, 0.167697520]}
    - {position: [-0.238279, -0.510990, 1.205212], rotation_wxyz: [0.552715721, -0.807917867, 0.135199084, -0.153281635]}
    - {position: [0.238279, -0.510990, 0.794788], rotation_wxyz: [0.772166704, -0.570935804, -0.054974865, 0.273438571]}
    - {position: [0.085979, -0.487612, 1.069587], rotation_wxyz: [0.656034048, -0.744359192, -0.124563009, 0.005725122]}
ambient: [1.0, 1.0, 1.0]
background: [0.0, 0.0, 0.0, 1.0]
lights: []
