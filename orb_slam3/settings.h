// Camera / ORB settings in ORB-SLAM3's YAML format (File.version "1.0", Camera1.fx ...), so users can
// reuse their ORB-SLAM3 calibration files. Both plain YAML and OpenCV FileStorage files ("%YAML:1.0"
// first line) are accepted; the old ORB-SLAM2 keys (Camera.fx ...) are accepted as a fallback.
#pragma once

#include <string>

#include "core/camera.h"

namespace geogs::orb {

struct OrbSlamSettings {
  PinholeIntrinsics camera;       ///< Camera1.fx/fy/cx/cy, Camera1.k1/k2/p1/p2/k3, Camera.width/height
  double fps = 30.0;              ///< Camera.fps: sets the max frames between keyframes
  bool rgb = true;                ///< Camera.RGB: 1 = images arrive R,G,B (informational: we always get RGB)
  double baseline_m = 0.08;       ///< Stereo.b: virtual stereo baseline in metres
  double th_depth_factor = 40.0;  ///< Stereo.ThDepth: close/far threshold in baselines
  double depth_map_factor = 1.0;  ///< RGBD.DepthMapFactor: raw depth units per metre (informational)
  /// RGBD.DepthNoiseCoeff (our extension, ignored by ORB-SLAM3): depth noise sigma_z = k z^2 in 1/m.
  /// > 0 selects the disparity residual with that noise for bundle adjustment and pose optimisation
  /// (sensors with accurate, registered depth: synthetic, Replica); 0 (default) keeps ORB-SLAM's u_r
  /// residual (raw Kinect data, whose depth is not registered to the colour image).
  double depth_noise_coeff = 0.0;
  /// Tracking.DenseDepthWeight (our extension): weight of the dense point-to-plane depth term in the
  /// local-map pose optimisation (DenseDepthOptions::weight). 0 (default) = ORB-SLAM3's features only.
  double dense_depth_weight = 0.0;
  /// Camera1.RollingShutterReadout (our extension): seconds from the first to the last row of a
  /// rolling-shutter colour image; keypoints are moved to the middle row's time with the motion model's
  /// velocity (rolling_shutter.h). 0 (default) = global shutter, as ORB-SLAM3.
  double rolling_shutter_readout = 0.0;
  int n_features = 1000;          ///< ORBextractor.nFeatures
  double scale_factor = 1.2;      ///< ORBextractor.scaleFactor
  int n_levels = 8;               ///< ORBextractor.nLevels
  int ini_th_fast = 20;           ///< ORBextractor.iniThFAST
  int min_th_fast = 7;            ///< ORBextractor.minThFAST
  std::string source;             ///< file the settings came from (for messages)

  /// bf = baseline * fx: virtual right coordinate u_r = u - bf / depth (ORB-SLAM3 RGB-D).
  double bf() const { return baseline_m * camera.fx; }
  /// Close/far depth threshold in metres: ThDepth * b (ORB-SLAM3's mThDepth).
  double thDepthMetres() const { return th_depth_factor * baseline_m; }
  /// Throws InputError naming the field, its value and the rule.
  void Check() const;
};

/// Reads an ORB-SLAM3 camera file. Errors name the file, the key (and line when known) and the value.
OrbSlamSettings loadOrbSlamSettings(const std::string& yaml_path);
/// Same from a YAML string; `where` names the source in messages.
OrbSlamSettings parseOrbSlamSettings(const std::string& yaml_text, const std::string& where);
/// The settings as an ORB-SLAM3 camera file naming every key this project reads, defaults filled in (ORB-SLAM3
/// names: Stereo.b, not ORB-SLAM2's Camera.bf), numbers as the shortest text that reads back exactly: parsing it
/// gives these settings again. `header` (comment lines, each starting with '#') goes after the %YAML line.
std::string orbSlamSettingsToYaml(const OrbSlamSettings& settings, const std::string& header = "");

}  // namespace geogs::orb
