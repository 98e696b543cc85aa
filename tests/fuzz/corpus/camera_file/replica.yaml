%YAML:1.0
# Replica (NICE-SLAM renders, all scenes): ideal pinhole 1200x680, depth PNG scale 6553.5.
File.version: "1.0"
Camera.type: "PinHole"
Camera1.fx: 600.0
Camera1.fy: 600.0
Camera1.cx: 599.5
Camera1.cy: 339.5
Camera1.k1: 0.0
Camera1.k2: 0.0
Camera1.p1: 0.0
Camera1.p2: 0.0
Camera1.k3: 0.0
Camera.width: 1200
Camera.height: 680
Camera.fps: 30
Camera.RGB: 1
Stereo.ThDepth: 40.0
Stereo.b: 0.08
RGBD.DepthMapFactor: 6553.5
# Rendered depth is exact and registered: trust it (sigma_z = k z^2; see OptimizerOptions).
RGBD.DepthNoiseCoeff: 0.003
ORBextractor.nFeatures: 1000
ORBextractor.scaleFactor: 1.2
ORBextractor.nLevels: 8
ORBextractor.iniThFAST: 20
ORBextractor.minThFAST: 7
