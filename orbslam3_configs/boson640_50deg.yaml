%YAML:1.0
# FLIR Boson 640 (640x512, 12 um pixel pitch) with the 50 deg HFOV lens option.
# Camera1.fx = fy = (640/2) / tan(50 deg / 2) = 686.242 px (nominal HFOV; an ideal
# pinhole of 8.23 mm at 12 um), cx/cy = the image centre ((W-1)/2, (H-1)/2).
# Distortion is ZERO AS A PLACEHOLDER: replace fx fy cx cy k1 k2 p1 p2 k3 with your own
# calibration of your camera (e.g. ROS camera_calibration on a heated checkerboard),
# or let `thermbench convert` write orbslam3.yaml from the bag's camera_info.
# Camera.fps 60 is the Boson's full rate; set the rate you recorded at.
# RGBD.DepthMapFactor 5000 matches the depth PNGs `thermbench convert` writes.
# Written by thermbench.slam.settings.orbslam3_settings(Intrinsics(640, 512, 686.242, 686.242, 319.5, 255.5), fps=60).
# ORB-SLAM3 settings (v1.0 format) written by thermbench.
# Reals must keep their decimal point: ORB-SLAM3 exits on "Camera1.fx: 450".

File.version: "1.0"
Camera.type: "PinHole"
Camera1.fx: 686.242
Camera1.fy: 686.242
Camera1.cx: 319.5
Camera1.cy: 255.5
Camera1.k1: 0.0
Camera1.k2: 0.0
Camera1.p1: 0.0
Camera1.p2: 0.0
Camera1.k3: 0.0
Camera.width: 640
Camera.height: 512
Camera.fps: 60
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
