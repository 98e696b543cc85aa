#include "orb_slam3/settings.h"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <fstream>
#include <sstream>

#include "core/camera_keys.h"
#include "core/camera_yaml.h"
#include "core/error.h"

namespace geogs::orb {
namespace {

// Looks up "A.B" as a flat key (ORB-SLAM3 files use dotted flat keys). Returns a null node if absent.
YAML::Node lookup(const YAML::Node& root, const std::string& key) {
  if (!root.IsMap()) return YAML::Node(YAML::NodeType::Undefined);
  // A non-scalar key (YAML's "? [a, b]" complex key) is no ORB-SLAM3 key: compared as a scalar it would throw
  // yaml-cpp's conversion error instead of an InputError (found by tests/fuzz/fuzz_camera_file.cpp).
  for (const auto& kv : root)
    if (kv.first.IsScalar() && kv.first.Scalar() == key) return kv.second;
  return YAML::Node(YAML::NodeType::Undefined);
}

YAML::Node lookupAny(const YAML::Node& root, std::initializer_list<const char*> keys, std::string* used) {
  for (const char* k : keys) {
    YAML::Node n = lookup(root, k);
    if (n) {
      *used = k;
      return n;
    }
  }
  *used = *keys.begin();
  return YAML::Node(YAML::NodeType::Undefined);
}

template <typename T>
T readScalar(const YAML::Node& root, const std::string& where, std::initializer_list<const char*> keys,
             bool required, T fallback) {
  std::string key;
  YAML::Node n = lookupAny(root, keys, &key);
  if (!n) {
    if (required) throwInputError(where, "missing required key '" + key + "'");
    return fallback;
  }
  const std::string at = where + ":" + std::to_string(n.Mark().line + 1);
  if (!n.IsScalar()) throwInputError(at, key, "<non-scalar>", "must be a scalar");
  try {
    T v = n.as<T>();
    if constexpr (std::is_floating_point_v<T>) {
      if (!std::isfinite(v)) throwInputError(at, key, n.as<std::string>(), "must be finite");
    }
    return v;
  } catch (const YAML::Exception&) {
    throwInputError(at, key, n.as<std::string>(), "is not a valid number");
  }
}

}  // namespace

void OrbSlamSettings::Check() const {
  const std::string w = source.empty() ? std::string("OrbSlamSettings") : source;
  camera.check(w + " (Camera1)");
  if (!(fps > 0 && fps <= 1000)) throwInputError(w, "Camera.fps", fps, "must be in (0, 1000]");
  if (!(baseline_m > 0)) throwInputError(w, "Stereo.b", baseline_m, "must be > 0 (virtual stereo baseline, m)");
  if (!(th_depth_factor > 0)) throwInputError(w, "Stereo.ThDepth", th_depth_factor, "must be > 0");
  if (!(depth_map_factor > 0)) throwInputError(w, "RGBD.DepthMapFactor", depth_map_factor, "must be > 0");
  if (!(depth_noise_coeff >= 0 && depth_noise_coeff < 1))
    throwInputError(w, "RGBD.DepthNoiseCoeff", depth_noise_coeff, "must be in [0, 1) (sigma_z = k z^2, 1/m)");
  if (!(std::isfinite(dense_depth_weight) && dense_depth_weight >= 0))
    throwInputError(w, "Tracking.DenseDepthWeight", dense_depth_weight, "must be finite and >= 0 (0 = off)");
  if (!(rolling_shutter_readout >= 0 && rolling_shutter_readout * fps <= 1.0))
    throwInputError(w, "Camera1.RollingShutterReadout", rolling_shutter_readout,
                    "must be in [0, 1 / Camera.fps] (seconds from the first to the last row; 0 = global shutter)");
  if (!(n_features >= 50 && n_features <= 20000))
    throwInputError(w, "ORBextractor.nFeatures", n_features, "must be in [50, 20000]");
  if (!(scale_factor > 1.0 && scale_factor <= 2.0))
    throwInputError(w, "ORBextractor.scaleFactor", scale_factor, "must be in (1, 2]");
  if (!(n_levels >= 1 && n_levels <= 16)) throwInputError(w, "ORBextractor.nLevels", n_levels, "must be in [1, 16]");
  if (!(ini_th_fast >= 1 && ini_th_fast <= 255))
    throwInputError(w, "ORBextractor.iniThFAST", ini_th_fast, "must be in [1, 255]");
  if (!(min_th_fast >= 1 && min_th_fast <= ini_th_fast))
    throwInputError(w, "ORBextractor.minThFAST", min_th_fast, "must be in [1, iniThFAST]");
}

OrbSlamSettings parseOrbSlamSettings(const std::string& yaml_text, const std::string& where) {
  // OpenCV FileStorage writes "%YAML:1.0" (not valid YAML 1.2 for yaml-cpp): that line is blanked out, keeping
  // the line count so that reported line numbers match the file.
  // OpenCV also reads "key:value" without the space (ORB-SLAM2's TUM1.yaml has "Viewer.PointSize:2").
  checkCameraFileKeys(yaml_text, where);  // every key known, none twice, integers decimal (core/camera_keys.h)
  const std::string text = normalizeOpenCvYaml(yaml_text);
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::ParserException& e) {
    throwInputError(where + ":" + std::to_string(e.mark.line + 1), std::string("YAML parse error: ") + e.msg);
  }
  if (!root.IsMap()) throwInputError(where, "top level must be a YAML map of ORB-SLAM3 keys");

  OrbSlamSettings s;
  s.source = where;
  std::string key;
  YAML::Node version = lookupAny(root, {"File.version"}, &key);
  if (version && version.IsScalar() && version.as<std::string>() != "1.0")
    throwInputError(where + ":" + std::to_string(version.Mark().line + 1), "File.version", version.as<std::string>(),
                    "must be \"1.0\" (ORB-SLAM3 settings format)");
  if (YAML::Node type = lookup(root, "Camera.type"); type && type.IsScalar())
    checkPinholeCameraType(type.Scalar(), where + ":" + std::to_string(type.Mark().line + 1));
  PinholeIntrinsics& c = s.camera;
  c.fx = readScalar<double>(root, where, {"Camera1.fx", "Camera.fx"}, true, 0);
  c.fy = readScalar<double>(root, where, {"Camera1.fy", "Camera.fy"}, true, 0);
  c.cx = readScalar<double>(root, where, {"Camera1.cx", "Camera.cx"}, true, 0);
  c.cy = readScalar<double>(root, where, {"Camera1.cy", "Camera.cy"}, true, 0);
  c.dist[0] = readScalar<double>(root, where, {"Camera1.k1", "Camera.k1"}, false, 0);
  c.dist[1] = readScalar<double>(root, where, {"Camera1.k2", "Camera.k2"}, false, 0);
  c.dist[2] = readScalar<double>(root, where, {"Camera1.p1", "Camera.p1"}, false, 0);
  c.dist[3] = readScalar<double>(root, where, {"Camera1.p2", "Camera.p2"}, false, 0);
  c.dist[4] = readScalar<double>(root, where, {"Camera1.k3", "Camera.k3"}, false, 0);
  c.width = readScalar<int>(root, where, {"Camera.width"}, true, 0);
  c.height = readScalar<int>(root, where, {"Camera.height"}, true, 0);
  s.fps = readScalar<double>(root, where, {"Camera.fps"}, false, s.fps);
  s.rgb = readScalar<int>(root, where, {"Camera.RGB"}, false, 1) != 0;
  s.th_depth_factor = readScalar<double>(root, where, {"Stereo.ThDepth", "ThDepth"}, true, 0);
  // ORB-SLAM3 RGB-D files give the baseline as Stereo.b; ORB-SLAM2 files give bf = b * fx.
  if (lookup(root, "Stereo.b")) {
    s.baseline_m = readScalar<double>(root, where, {"Stereo.b"}, true, 0);
  } else if (lookup(root, "Camera.bf")) {
    s.baseline_m = readScalar<double>(root, where, {"Camera.bf"}, true, 0) / c.fx;
  } else {
    throwInputError(where, "missing required key 'Stereo.b' (or ORB-SLAM2 'Camera.bf')");
  }
  s.depth_map_factor = readScalar<double>(root, where, {"RGBD.DepthMapFactor", "DepthMapFactor"}, false, 1.0);
  s.depth_noise_coeff = readScalar<double>(root, where, {"RGBD.DepthNoiseCoeff"}, false, 0.0);
  s.dense_depth_weight = readScalar<double>(root, where, {"Tracking.DenseDepthWeight"}, false, 0.0);
  s.rolling_shutter_readout = readScalar<double>(root, where, {"Camera1.RollingShutterReadout"}, false, 0.0);
  s.n_features = readScalar<int>(root, where, {"ORBextractor.nFeatures"}, true, 0);
  s.scale_factor = readScalar<double>(root, where, {"ORBextractor.scaleFactor"}, true, 0);
  s.n_levels = readScalar<int>(root, where, {"ORBextractor.nLevels"}, true, 0);
  s.ini_th_fast = readScalar<int>(root, where, {"ORBextractor.iniThFAST"}, true, 0);
  s.min_th_fast = readScalar<int>(root, where, {"ORBextractor.minThFAST"}, true, 0);
  s.Check();
  return s;
}

OrbSlamSettings loadOrbSlamSettings(const std::string& yaml_path) {
  std::ifstream in(yaml_path);
  if (!in) throwInputError(yaml_path, "cannot open ORB-SLAM3 settings file");
  std::stringstream ss;
  ss << in.rdbuf();
  return parseOrbSlamSettings(ss.str(), yaml_path);
}

}  // namespace geogs::orb
