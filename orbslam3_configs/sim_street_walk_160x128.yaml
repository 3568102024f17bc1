%YAML:1.0
# thermbench simulator thermal camera, 160x128, seed 0 (the default of
# `thermbench simulate`, and the example bags), scenario(s): street_walk.
# Intrinsics from thermbench.sim.record.build_scenario(SimOptions(scenario,
# thermal_size=(160, 128), seed=0)).rig.thermal: a 50 deg HFOV Boson-like pinhole
# without distortion, with a principal point offset that depends on the seed (other
# seeds need other settings: `thermbench convert` writes them with the sequence).
# Written by orbslam3_settings(camera, fps=30) (the simulator's thermal rate).
# ORB-SLAM3 settings (v1.0 format) written by thermbench.
# Reals must keep their decimal point: ORB-SLAM3 exits on "Camera1.fx: 450".
# ORB-SLAM3 resizes the 160x128 frames to 320x256; Camera1.cx/cy are
# shifted so that its scaled principal point is exact.

File.version: "1.0"
Camera.type: "PinHole"
Camera1.fx: 171.561
Camera1.fy: 171.876
Camera1.cx: 79.164
Camera1.cy: 64.951
Camera1.k1: 0.0
Camera1.k2: 0.0
Camera1.p1: 0.0
Camera1.p2: 0.0
Camera1.k3: 0.0
Camera.width: 160
Camera.height: 128
Camera.newWidth: 320
Camera.newHeight: 256
Camera.fps: 30
Camera.RGB: 0
Stereo.ThDepth: 100.0
Stereo.b: 0.05
RGBD.DepthMapFactor: 5000.0
ORBextractor.nFeatures: 1000
ORBextractor.scaleFactor: 1.2
ORBextractor.nLevels: 7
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
