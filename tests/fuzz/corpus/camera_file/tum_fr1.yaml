%YAML:1.0
# TUM RGB-D freiburg1 (Kinect v1): calibration from the TUM benchmark page, as ORB-SLAM3's TUM1.yaml.
File.version: "1.0"
Camera.type: "PinHole"
Camera1.fx: 517.306408
Camera1.fy: 516.469215
Camera1.cx: 318.64304
Camera1.cy: 255.313989
Camera1.k1: 0.262383
Camera1.k2: -0.953104
Camera1.p1: -0.005358
Camera1.p2: 0.002628
Camera1.k3: 1.163314
# Rolling-shutter readout of the colour camera (Kinect v1), our extension: left at 0 (global shutter) because no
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
