%YAML:1.0
# thermbench simulator thermal camera, 640x512, seed 0 (the default of
# `thermbench simulate`, and the example bags), scenario(s): street_walk.
# Intrinsics from thermbench.sim.record.build_scenario(SimOptions(scenario,
# thermal_size=(640, 512), seed=0)).rig.thermal: a 50 deg HFOV Boson-like pinhole
# without distortion, with a principal point offset that depends on the seed (other
# seeds need other settings: `thermbench convert` writes them with the sequence).
# Written by orbslam3_settings(camera, fps=30) (the simulator's thermal rate).
# ORB-SLAM3 settings (v1.0 format) written by thermbench.
# Reals must keep their decimal point: ORB-SLAM3 exits on "Camera1.fx: 450".

File.version: "1.0"
Camera.type: "PinHole"
Camera1.fx: 686.242
Camera1.fy: 687.504
Camera1.cx: 317.155
Camera1.cy: 260.306
Camera1.k1: 0.0
Camera1.k2: 0.0
Camera1.p1: 0.0
Camera1.p2: 0.0
Camera1.k3: 0.0
Camera.width: 640
Camera.height: 512
Camera.fps: 30
Camera.RGB: 0
Stereo.ThDepth: 100.0
Stereo.b: 0.05
RGBD.DepthMapFactor: 5000.0
ORBextractor.nFeatures: 1000
ORBextractor.scaleFactor: 1.2
ORBextractor.nLevels: 8
ORBextractor.iniThFAST: 20
ORBextractor.minThFAST: 7
Viewer.KeyFrameSize: 0.05
Viewer.KeyFrameLineWidth: 1.0
Viewer.GraphLineWidth: 0.9
Viewer.PointSize: 2.0
Viewer.CameraSize: 0.08
Viewer.CameraLineWidth: 3.0
Viewer.ViewpointX: 0.0
Viewer.ViewpointY: -0.7
Viewer.ViewpointZ: -1.8
Viewer.ViewpointF: 500.0
