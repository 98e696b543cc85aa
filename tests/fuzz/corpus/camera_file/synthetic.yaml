%YAML:1.0
# Synthetic sequences (build/bin/generate_synthetic and the tests' room): ideal pinhole, 640x480,
# f = 525 px (Kinect / TUM ROS default), principal point at the image centre, no distortion.
File.version: "1.0"
Camera.type: "PinHole"
Camera1.fx: 525.0
Camera1.fy: 525.0
Camera1.cx: 319.5
Camera1.cy: 239.5
Camera1.k1: 0.0
Camera1.k2: 0.0
Camera1.p1: 0.0
Camera1.p2: 0.0
Camera1.k3: 0.0
Camera.width: 640
Camera.height: 480
Camera.fps: 30
Camera.RGB: 1
Stereo.ThDepth: 40.0
Stereo.b: 0.08
RGBD.DepthMapFactor: 5000.0
# Rendered depth is exact and registered: trust it (sigma_z = k z^2; see OptimizerOptions).
RGBD.DepthNoiseCoeff: 0.003
# Dense point-to-plane depth term in the local-map pose optimisation (DenseDepthOptions; 0 = off =
# ORB-SLAM3). Exact, registered depth: one depth sample weighs as much as one feature residual.
# Generated sequences, deterministic: fr1_desk 0.235 -> 0.178 cm, loop 0.261 -> 0.197, loop seed 7
# 0.220 -> 0.174 (BENCHMARKS.md, Tracking, 2026-12-14). Off for raw Kinect data (sevenscenes.yaml).
Tracking.DenseDepthWeight: 1.0
ORBextractor.nFeatures: 1000
ORBextractor.scaleFactor: 1.2
ORBextractor.nLevels: 8
ORBextractor.iniThFAST: 20
ORBextractor.minThFAST: 7
