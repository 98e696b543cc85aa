%YAML:1.0
# TUM RGB-D freiburg3 (Asus Xtion): images are already undistorted (TUM benchmark page), as ORB-SLAM3's TUM3.yaml.
File.version: "1.0"
Camera.type: "PinHole"
Camera1.fx: 535.4
Camera1.fy: 539.2
Camera1.cx: 320.1
Camera1.cy: 247.6
Camera1.k1: 0.0
Camera1.k2: 0.0
Camera1.p1: 0.0
Camera1.p2: 0.0
Camera1.k3: 0.0
# Rolling-shutter readout of the colour camera (Asus Xtion), our extension: left at 0 (global shutter) because no
# TUM sequence was at hand to calibrate it. Run scripts/calibrate_rolling_shutter.sh on a sequence of this
# camera and set the value it prints (7-Scenes' Kinect v1 gave 0.02 s; BENCHMARKS.md, session 8).
Camera1.RollingShutterReadout: 0.0
Camera.width: 640
Camera.height: 480
Camera.fps: 30
Camera.RGB: 1
Stereo.ThDepth: 40.0
Stereo.b: 0.08
RGBD.DepthMapFactor: 5000.0
ORBextractor.nFeatures: 1000
ORBextractor.scaleFactor: 1.2
ORBextractor.nLevels: 8
ORBextractor.iniThFAST: 20
ORBextractor.minThFAST: 7
