#include "core/camera_yaml.h"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "core/error.h"

namespace geogs {
namespace {

// Finds the first of `keys` present in the map (a default YAML::Node is a defined null, so
// presence is reported separately).
bool findKey(const YAML::Node& root, std::initializer_list<const char*> keys, std::string* used, YAML::Node* out) {
  for (const char* k : keys) {
    const YAML::Node n = root[k];
    if (n.IsDefined()) {
      *used = k;
      *out = n;
      return true;
    }
  }
  return false;
}

double readNumber(const std::string& path, const YAML::Node& root, std::initializer_list<const char*> keys,
                  bool required, double fallback) {
  std::string key;
  YAML::Node n;
  if (!findKey(root, keys, &key, &n)) {
    if (!required) return fallback;
    throwInputError(path, std::string("missing key ") + *keys.begin());
  }
  double v = 0;
  try {
    v = n.as<double>();
  } catch (const YAML::Exception&) {
    throwInputError(path + ":" + std::to_string(n.Mark().line + 1), key, YAML::Dump(n), "must be a number");
  }
  if (!std::isfinite(v)) throwInputError(path + ":" + std::to_string(n.Mark().line + 1), key, v, "must be finite");
  return v;
}

}  // namespace

CameraFile readCameraYaml(const std::string& path) {
  std::ifstream in(path);
  if (!in) throwInputError(path, "cannot open camera file (missing or unreadable)");
  std::stringstream text;
  std::string line;
  bool first = true;
  while (std::getline(in, line)) {
    // Keep line numbers: replace the OpenCV directive by an empty line.
    if (first && line.rfind("%YAML", 0) == 0) line.clear();
    first = false;
    text << line << '\n';
  }
  YAML::Node root;
  try {
    root = YAML::Load(text.str());
  } catch (const YAML::Exception& e) {
    throwInputError(path + ":" + std::to_string(e.mark.line + 1), "invalid YAML: " + e.msg);
  }
  if (!root.IsMap()) throwInputError(path, "camera file must be a YAML map of 'key: value' lines");
  CameraFile cf;
  PinholeIntrinsics& k = cf.intrinsics;
  k.fx = readNumber(path, root, {"Camera1.fx", "Camera.fx"}, true, 0);
  k.fy = readNumber(path, root, {"Camera1.fy", "Camera.fy"}, true, 0);
  k.cx = readNumber(path, root, {"Camera1.cx", "Camera.cx"}, true, 0);
  k.cy = readNumber(path, root, {"Camera1.cy", "Camera.cy"}, true, 0);
  k.dist[0] = readNumber(path, root, {"Camera1.k1", "Camera.k1"}, false, 0);
  k.dist[1] = readNumber(path, root, {"Camera1.k2", "Camera.k2"}, false, 0);
  k.dist[2] = readNumber(path, root, {"Camera1.p1", "Camera.p1"}, false, 0);
  k.dist[3] = readNumber(path, root, {"Camera1.p2", "Camera.p2"}, false, 0);
  k.dist[4] = readNumber(path, root, {"Camera1.k3", "Camera.k3"}, false, 0);
  const double w = readNumber(path, root, {"Camera.width", "Camera.w"}, false, 0);
  const double h = readNumber(path, root, {"Camera.height", "Camera.h"}, false, 0);
  if (w < 0 || w != std::floor(w)) throwInputError(path, "Camera.width", w, "must be a non-negative integer");
  if (h < 0 || h != std::floor(h)) throwInputError(path, "Camera.height", h, "must be a non-negative integer");
  k.width = static_cast<int>(w);
  k.height = static_cast<int>(h);
  // Validate focal lengths etc.; width/height are checked by the caller once the images are known.
  PinholeIntrinsics probe = k;
  if (probe.width == 0) probe.width = 1;
  if (probe.height == 0) probe.height = 1;
  probe.check(path);
  const double df = readNumber(path, root, {"RGBD.DepthMapFactor", "DepthMapFactor"}, false, 0);
  if (df != 0) {
    if (!(df > 0)) throwInputError(path, "DepthMapFactor", df, "must be > 0");
    cf.depth_factor = df;
  }
  return cf;
}

void writeCameraYaml(const std::string& path, const PinholeIntrinsics& k, double depth_factor) {
  k.check(path);
  std::ofstream out(path);
  if (!out) throwInputError(path, "cannot open for writing (directory missing or not writable?)");
  char buf[128];
  auto put = [&](const char* key, double v) {
    std::snprintf(buf, sizeof(buf), "%s: %.9g\n", key, v);
    out << buf;
  };
  out << "%YAML:1.0\n# Pinhole camera (ORB-SLAM3 settings style). Written by GeoGS-SLAM.\n";
  out << "File.version: \"1.0\"\nCamera.type: \"PinHole\"\n";
  put("Camera1.fx", k.fx);
  put("Camera1.fy", k.fy);
  put("Camera1.cx", k.cx);
  put("Camera1.cy", k.cy);
  put("Camera1.k1", k.dist[0]);
  put("Camera1.k2", k.dist[1]);
  put("Camera1.p1", k.dist[2]);
  put("Camera1.p2", k.dist[3]);
  put("Camera1.k3", k.dist[4]);
  out << "Camera.width: " << k.width << "\nCamera.height: " << k.height << "\n";
  if (depth_factor > 0) put("RGBD.DepthMapFactor", depth_factor);
  out.flush();
  if (!out) throwInputError(path, "I/O error while writing");
}

}  // namespace geogs
