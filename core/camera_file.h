// Camera files in ORB-SLAM3's settings format, so that users can reuse their ORB-SLAM3 calibration files:
//   %YAML:1.0
//   File.version: "1.0"
//   Camera.type: "PinHole"
//   Camera1.fx: 517.3   (ORB-SLAM3 v1.0 names; ORB-SLAM2's "Camera.fx" names are accepted as aliases)
//   Camera1.k1: 0.26 ... Camera1.k3 (optional distortion)
//   Camera.width: 640
//   Camera.height: 480
//   Stereo.ThDepth: 40.0, Stereo.b: 0.08 (ORB-SLAM2: ThDepth, Camera.bf = b * fx)
//   RGBD.DepthMapFactor: 5000.0   (ORB-SLAM2: DepthMapFactor)
//   ORBextractor.nFeatures: 1000 ...
// One file, one reader: the sequence loaders take the intrinsics and depth factor from it (CameraFileUse::
// kIntrinsics), the tracker everything (kTracking). Both go through one OptionTable (core/option_table.h), so that
// every key is known (a misspelt `Tracking.DenseDepthWeigth` would otherwise run without the dense term), none is
// given twice, integers are decimal ("0320" is 320 to one reader and octal 208 to another) and every value has
// the same rule in both; `--set Camera1.fx=...` overrides a key with the file's rules. ORB-SLAM3 keys that
// would change its results and that this project does not implement (Camera.newWidth, System.thFarPoints,
// Camera2.*, IMU.*, ...) are errors; Viewer.* and the Atlas file names are accepted and ignored.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "core/camera.h"

namespace geogs {

class OptionTable;

/// What a reader needs from the file: the required keys and the rules Check() applies.
enum class CameraFileUse {
  kIntrinsics,  ///< Camera1.fx / fy / cx / cy required; the size may come from the images
  kTracking,    ///< also Camera.width / height, Stereo.ThDepth, Stereo.b (or Camera.bf), ORBextractor.*
};

struct CameraFileOptions {
  std::string file_version = "1.0";  ///< File.version: "1.0" when given (ORB-SLAM3 settings format)
  std::string camera_type = "PinHole";  ///< Camera.type: PinHole (the RGB-D pipeline has no fisheye model)
  /// Camera1.fx/fy/cx/cy, Camera1.k1/k2/p1/p2/k3 (0 when absent), Camera.width/height (0: from the images, for
  /// CameraFileUse::kIntrinsics).
  PinholeIntrinsics camera;
  double fps = 30.0;              ///< Camera.fps: sets the max frames between keyframes
  bool rgb = true;                ///< Camera.RGB: 1 = images arrive R,G,B (informational: we always get RGB)
  double baseline_m = 0.08;       ///< Stereo.b: virtual stereo baseline in metres
  double th_depth_factor = 40.0;  ///< Stereo.ThDepth: close/far threshold in baselines
  /// RGBD.DepthMapFactor: raw depth units per metre; 0 = not given (the dataset format's default then applies:
  /// TUM 5000, Replica 6553.5, 7-Scenes 1000).
  double depth_map_factor = 0.0;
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
  /// The rules of `use`; throws InputError naming the file (`source`), the key, its value and the rule.
  void Check(CameraFileUse use = CameraFileUse::kTracking) const;
};

/// The file's keys bound to `options`' fields, in the order the writer lists them (ORB-SLAM3's names first,
/// ORB-SLAM2's as aliases; Camera.bf is read, as Stereo.b = bf / fx, but not written).
void bindCameraFileOptions(OptionTable& table, CameraFileOptions& options);
/// Whether `name` is a key (or alias) of a camera file: `--set` sends it to the camera file, not the mapper's.
bool isCameraFileKey(const std::string& name);

/// Reads a camera file's text (`where` names it in messages), then the `--set`-style `overrides` ("key=value",
/// in order), then Check(use) once. Errors: "<file>:<line>: <key> = <value>: <rule>".
CameraFileOptions parseCameraFile(const std::string& text, const std::string& where,
                                  CameraFileUse use = CameraFileUse::kTracking,
                                  const std::vector<std::string>& overrides = {});
/// The same from the file at `path` ("cannot open camera file" if it cannot be read).
CameraFileOptions loadCameraFile(const std::string& path, CameraFileUse use = CameraFileUse::kTracking,
                                 const std::vector<std::string>& overrides = {});
/// The options as a camera file naming every key this project reads, defaults filled in (ORB-SLAM3 names:
/// Stereo.b, not ORB-SLAM2's Camera.bf), numbers as the shortest text that reads back exactly: parsing it gives
/// these options again. `header` (comment lines, each starting with '#') goes after the %YAML line.
std::string cameraFileToYaml(const CameraFileOptions& options, const std::string& header = "");
/// Every key with its built-in default, type and meaning (--help-camera).
std::string describeCameraFileKeys();

/// What a sequence loader takes from a camera file.
struct CameraFile {
  PinholeIntrinsics intrinsics;        ///< width/height 0 if the file has none
  std::optional<double> depth_factor;  ///< raw depth units per metre, if given
};
/// loadCameraFile(path, CameraFileUse::kIntrinsics, overrides), as the loaders need it.
CameraFile readCameraYaml(const std::string& path, const std::vector<std::string>& overrides = {});

/// Writes intrinsics (and the depth factor if > 0) as a camera file (the synthetic generator's camera.yaml,
/// the viewer's screenshot camera).
void writeCameraYaml(const std::string& path, const PinholeIntrinsics& intrinsics, double depth_factor);

}  // namespace geogs
