// Camera files in the ORB-SLAM3 settings style (what the tracker's cfg/*.yaml use), e.g.
//   %YAML:1.0
//   Camera.type: "PinHole"
//   Camera1.fx: 517.3   (ORB-SLAM3 v1.0 names; the older "Camera.fx" names are accepted too)
//   Camera1.k1: 0.26 ... Camera1.k3 (optional distortion)
//   Camera.width: 640
//   Camera.height: 480
//   RGBD.DepthMapFactor: 5000.0   (older files: DepthMapFactor)
// The "%YAML:1.0" directive that OpenCV writes (and yaml-cpp rejects) is skipped, and OpenCV's "key:value"
// (no space after the colon, as in ORB-SLAM2's TUM1.yaml "Viewer.PointSize:2") is read as "key: value".
// Camera.type, when present, must be "PinHole" (the RGB-D pipeline has no fisheye model).
#pragma once

#include <optional>
#include <string>

#include "core/camera.h"

namespace geogs {

struct CameraFile {
  PinholeIntrinsics intrinsics;        ///< width/height 0 if the file has none
  std::optional<double> depth_factor;  ///< raw depth units per metre, if given
};

/// OpenCV FileStorage YAML text as yaml-cpp reads it, line numbers unchanged: a leading "%YAML..." directive
/// becomes an empty line, and a line "Key:value" (Key = letters, digits, '_', '.', at the start of the line;
/// no space after the colon) becomes "Key: value".
std::string normalizeOpenCvYaml(const std::string& text);

/// Throws InputError (where, "Camera.type", value) unless value is "PinHole" (ORB-SLAM3's name).
void checkPinholeCameraType(const std::string& value, const std::string& where);

/// Throws InputError naming the file and key for a missing file, bad YAML, a missing fx/fy/cx/cy
/// or a non-numeric / non-finite / non-positive value.
CameraFile readCameraYaml(const std::string& path);

/// Writes intrinsics (and the depth factor if > 0) in the format above.
void writeCameraYaml(const std::string& path, const PinholeIntrinsics& intrinsics, double depth_factor);

}  // namespace geogs
