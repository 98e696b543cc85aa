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

#include <initializer_list>
#include <memory>
#include <optional>
#include <string>

#include "core/camera.h"

namespace YAML {
class Node;
}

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

/// A camera file read once: every key checked (core/camera_keys.h), OpenCV's dialect normalised, parsed. The one
/// reader of camera files: the sequence loaders' intrinsics (readCameraYaml) and the tracker's settings
/// (orb::parseOrbSlamSettings) both take their values from it, with the same rules for every value:
///   numbers finite, integers integral and in range, the first present of a key's aliases (ORB-SLAM3's
///   Camera1.fx before ORB-SLAM2's Camera.fx); errors "<file>:<line>: <key> = <value>: <rule>".
class CameraFileReader {
 public:
  /// `where` names the source in messages (a path). Throws InputError for unknown / duplicate keys,
  /// non-decimal integers, invalid YAML or a top level that is not a map.
  CameraFileReader(const std::string& text, std::string where);
  /// Reads the file at `path` ("cannot open camera file" if it cannot).
  static CameraFileReader load(const std::string& path);
  ~CameraFileReader();
  CameraFileReader(CameraFileReader&&) noexcept;

  const std::string& where() const { return where_; }
  /// Whether any of `keys` is present.
  bool has(std::initializer_list<const char*> keys) const;
  /// The value of the first present of `keys` (aliases, preferred first); `fallback` if none is present and
  /// `required` is false, else "missing required key '<first key>'".
  double number(std::initializer_list<const char*> keys, bool required, double fallback = 0) const;
  /// The same for an integer in [lo, hi] (a number with a fractional part is an error).
  int integer(std::initializer_list<const char*> keys, bool required, int fallback, int lo, int hi) const;
  /// The scalar text of `key`, if present and a scalar.
  std::optional<std::string> text(const char* key) const;
  /// "<where>:<line>" of `key` (or `where` if absent).
  std::string at(const char* key) const;

 private:
  /// The first present of `keys`: its name in *used, its node in *out.
  bool find(std::initializer_list<const char*> keys, std::string* used, YAML::Node* out) const;
  /// The finite number in node `n` of `key`.
  double numberOf(const YAML::Node& n, const std::string& key) const;
  std::string where_;
  std::unique_ptr<YAML::Node> root_;
};

/// Camera1.fx / fy / cx / cy (required), Camera1.k1 / k2 / p1 / p2 / k3 (0 if absent), ORB-SLAM2's Camera.*
/// names as aliases, and Camera.width / Camera.height (integers in [0, 65536]; required when `require_size`,
/// else 0 when absent); Camera.type, when present, must be PinHole. The focal lengths and centre are checked
/// (PinholeIntrinsics::check, with a placeholder size where the file gives none).
PinholeIntrinsics readPinholeIntrinsics(const CameraFileReader& file, bool require_size);

/// Throws InputError naming the file and key for a missing file, bad YAML, a missing fx/fy/cx/cy
/// or a non-numeric / non-finite / non-positive value.
CameraFile readCameraYaml(const std::string& path);

/// Writes intrinsics (and the depth factor if > 0) in the format above.
void writeCameraYaml(const std::string& path, const PinholeIntrinsics& intrinsics, double depth_factor);

}  // namespace geogs
