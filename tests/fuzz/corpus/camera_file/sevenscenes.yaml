%YAML:1.0
# Microsoft 7-Scenes (Kinect v1, 640x480): K from camera-intrinsics.txt (fx = fy = 585, c = (320, 240)),
# no distortion model published. Depth PNGs are millimetres.
File.version: "1.0"
Camera.type: "PinHole"
Camera1.fx: 585.0
Camera1.fy: 585.0
Camera1.cx: 320.0
Camera1.cy: 240.0
Camera1.k1: 0.0
Camera1.k2: 0.0
Camera1.p1: 0.0
Camera1.p2: 0.0
Camera1.k3: 0.0
# Rolling-shutter readout of the Kinect v1 colour camera (our extension, seconds first to last row; 0 = global
# shutter): self-calibrated without ground truth by scripts/calibrate_rolling_shutter.sh on these frames (lowest
# mean reprojection chi2 of the tracker's inliers among 0 / 10 / 20 / 30 ms, 3 runs each); BENCHMARKS.md, session 8.
Camera1.RollingShutterReadout: 0.02
Camera.width: 640
Camera.height: 480
Camera.fps: 30
Camera.RGB: 1
# Virtual stereo baseline (m) and close/far threshold in baselines (ORB-SLAM3's TUM files: 40 x 0.08 = 3.2 m).
Stereo.ThDepth: 40.0
Stereo.b: 0.08
RGBD.DepthMapFactor: 1000.0
ORBextractor.nFeatures: 1000
ORBextractor.scaleFactor: 1.2
ORBextractor.nLevels: 8
ORBextractor.iniThFAST: 20
ORBextractor.minThFAST: 7
