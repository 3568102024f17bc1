%YAML:1.0
# FLIR Boson 320 (320x256, 12 um pixel pitch) with the 50 deg HFOV lens option.
# Camera1.fx = fy = (320/2) / tan(50 deg / 2) = 343.121 px (nominal HFOV; an ideal
# pinhole of 4.12 mm at 12 um), cx/cy = the image centre ((W-1)/2, (H-1)/2).
# Distortion is ZERO AS A PLACEHOLDER: replace fx fy cx cy k1 k2 p1 p2 k3 with your own
# calibration of your camera (e.g. ROS camera_calibration on a heated checkerboard),
# or let `thermbench convert` write orbslam3.yaml from the bag's camera_info.
# Camera.fps 60 is the Boson's full rate; set the rate you recorded at.
# RGBD.DepthMapFactor 5000 matches the depth PNGs `thermbench convert` writes.
# Written by thermbench.slam.settings.orbslam3_settings(Intrinsics(320, 256, 343.121, 343.121, 159.5, 127.5), fps=60).
# ORB-SLAM3 settings (v1.0 format) written by thermbench.
# Reals must keep their decimal point: ORB-SLAM3 exits on "Camera1.fx: 450".

File.version: "1.0"
Camera.type: "PinHole"
Camera1.fx: 343.121
Camera1.fy: 343.121
Camera1.cx: 159.5
Camera1.cy: 127.5
Camera1.k1: 0.0
Camera1.k2: 0.0
Camera1.p1: 0.0
Camera1.p2: 0.0
Camera1.k3: 0.0
Camera.width: 320
Camera.height: 256
Camera.fps: 60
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
