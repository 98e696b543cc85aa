#include "core/camera_yaml.h"

#include <yaml-cpp/yaml.h>

#include <cctype>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "core/atomic_file.h"
#include "core/camera_keys.h"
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

std::string normalizeOpenCvYaml(const std::string& text) {
  std::string out;
  out.reserve(text.size() + 64);
  size_t pos = 0;
  bool first = true;
  while (pos < text.size()) {
    size_t eol = text.find('\n', pos);
    const bool last = eol == std::string::npos;
    std::string line = text.substr(pos, last ? std::string::npos : eol - pos);
    pos = last ? text.size() : eol + 1;
    if (first && line.rfind("%YAML", 0) == 0) line.clear();  // keeps the line count
    first = false;
    // "Key:value" -> "Key: value": a key made of [A-Za-z0-9_.] from column 0, then ':' and a non-blank.
    size_t k = 0;
    while (k < line.size() && (std::isalnum(static_cast<unsigned char>(line[k])) || line[k] == '_' || line[k] == '.'))
      ++k;
    if (k > 0 && k + 1 < line.size() && line[k] == ':' && line[k + 1] != ' ' && line[k + 1] != '\t' &&
        line[k + 1] != '\r' && line[k + 1] != ':')
      line.insert(k + 1, " ");
    out += line;
    if (!last) out += '\n';
  }
  return out;
}

void checkPinholeCameraType(const std::string& value, const std::string& where) {
  if (value != "PinHole")
    throwInputError(where, "Camera.type", value,
                    "must be \"PinHole\" (RGB-D tracking has no KannalaBrandt8 / fisheye or Rectified stereo model)");
}

CameraFile readCameraYaml(const std::string& path) {
  std::ifstream in(path);
  if (!in) throwInputError(path, "cannot open camera file (missing or unreadable)");
  std::stringstream text;
  text << in.rdbuf();
  checkCameraFileKeys(text.str(), path);
  YAML::Node root;
  try {
    root = YAML::Load(normalizeOpenCvYaml(text.str()));
  } catch (const YAML::Exception& e) {
    throwInputError(path + ":" + std::to_string(e.mark.line + 1), "invalid YAML: " + e.msg);
  }
  if (!root.IsMap()) throwInputError(path, "camera file must be a YAML map of 'key: value' lines");
  if (const YAML::Node type = root["Camera.type"]; type && type.IsScalar())
    checkPinholeCameraType(type.Scalar(), path + ":" + std::to_string(type.Mark().line + 1));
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
  // 65536: far above any RGB-D sensor, and keeps width * height * channels inside int arithmetic.
  if (w < 0 || w > 65536 || w != std::floor(w))
    throwInputError(path, "Camera.width", w, "must be an integer in [0, 65536]");
  if (h < 0 || h > 65536 || h != std::floor(h))
    throwInputError(path, "Camera.height", h, "must be an integer in [0, 65536]");
  k.width = static_cast<int>(w);
  k.height = static_cast<int>(h);
  // Validate focal lengths etc.; width/height are checked by the caller once the images are known.
  PinholeIntrinsics probe = k;
  if (probe.width == 0) probe.width = 1;
  if (probe.height == 0) probe.height = 1;
  probe.check(path);
  if (root["RGBD.DepthMapFactor"] || root["DepthMapFactor"]) {
    const double df = readNumber(path, root, {"RGBD.DepthMapFactor", "DepthMapFactor"}, true, 0);
    if (!(df > 0)) throwInputError(path, "RGBD.DepthMapFactor", df, "must be > 0 (raw depth units per metre)");
    cf.depth_factor = df;
  }
  return cf;
}

void writeCameraYaml(const std::string& path, const PinholeIntrinsics& k, double depth_factor) {
  k.check(path);
  std::ostringstream out;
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
  const std::string text = out.str();
  writeFileAtomically(path, [&](std::ostream& o) { o << text; });
}

}  // namespace geogs
