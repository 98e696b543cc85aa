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

CameraFileReader::CameraFileReader(const std::string& text, std::string where) : where_(std::move(where)) {
  checkCameraFileKeys(text, where_);  // every key known, none twice, integers decimal (core/camera_keys.h)
  root_ = std::make_unique<YAML::Node>();
  try {
    // OpenCV FileStorage writes "%YAML:1.0" (not YAML 1.2) and reads "key:value" without the space: both are
    // normalised with the line count kept, so that reported line numbers match the file.
    *root_ = YAML::Load(normalizeOpenCvYaml(text));
  } catch (const YAML::Exception& e) {
    throwInputError(where_ + ":" + std::to_string(e.mark.line + 1), "invalid YAML: " + e.msg);
  }
  if (!root_->IsMap()) throwInputError(where_, "camera file must be a YAML map of 'key: value' lines");
}

CameraFileReader::~CameraFileReader() = default;
CameraFileReader::CameraFileReader(CameraFileReader&&) noexcept = default;

CameraFileReader CameraFileReader::load(const std::string& path) {
  std::ifstream in(path);
  if (!in) throwInputError(path, "cannot open camera file (missing or unreadable)");
  std::stringstream text;
  text << in.rdbuf();
  if (in.bad()) throwInputError(path, "read error");
  return CameraFileReader(text.str(), path);
}

bool CameraFileReader::find(std::initializer_list<const char*> keys, std::string* used, YAML::Node* out) const {
  // Keys compared as scalars: a YAML complex key ("? [a, b]") is no camera-file key (and would throw
  // yaml-cpp's conversion error if compared as one).
  for (const char* k : keys)
    for (const auto& kv : *root_)
      if (kv.first.IsScalar() && kv.first.Scalar() == k) {
        *used = k;
        *out = kv.second;
        return true;
      }
  *used = *keys.begin();
  return false;
}

bool CameraFileReader::has(std::initializer_list<const char*> keys) const {
  std::string used;
  YAML::Node n;
  return find(keys, &used, &n);
}

std::string CameraFileReader::at(const char* key) const {
  std::string used;
  YAML::Node n;
  return find({key}, &used, &n) ? where_ + ":" + std::to_string(n.Mark().line + 1) : where_;
}

std::optional<std::string> CameraFileReader::text(const char* key) const {
  std::string used;
  YAML::Node n;
  if (!find({key}, &used, &n) || !n.IsScalar()) return std::nullopt;
  return n.Scalar();
}

double CameraFileReader::numberOf(const YAML::Node& n, const std::string& key) const {
  const std::string at = where_ + ":" + std::to_string(n.Mark().line + 1);
  if (!n.IsScalar()) throwInputError(at, key, YAML::Dump(n), "must be a number");
  double v = 0;
  try {
    v = n.as<double>();
  } catch (const YAML::Exception&) {
    throwInputError(at, key, n.Scalar(), "must be a number");
  }
  if (!std::isfinite(v)) throwInputError(at, key, n.Scalar(), "must be finite");
  return v;
}

double CameraFileReader::number(std::initializer_list<const char*> keys, bool required, double fallback) const {
  std::string key;
  YAML::Node n;
  if (!find(keys, &key, &n)) {
    if (required) throwInputError(where_, "missing required key '" + key + "'");
    return fallback;
  }
  return numberOf(n, key);
}

int CameraFileReader::integer(std::initializer_list<const char*> keys, bool required, int fallback, int lo,
                              int hi) const {
  std::string key;
  YAML::Node n;
  if (!find(keys, &key, &n)) {
    if (required) throwInputError(where_, "missing required key '" + key + "'");
    return fallback;
  }
  const double v = numberOf(n, key);
  if (v != std::floor(v) || v < lo || v > hi)
    throwInputError(where_ + ":" + std::to_string(n.Mark().line + 1), key, n.Scalar(),
                    "must be an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
  return static_cast<int>(v);
}

PinholeIntrinsics readPinholeIntrinsics(const CameraFileReader& f, bool require_size) {
  if (const std::optional<std::string> type = f.text("Camera.type")) checkPinholeCameraType(*type, f.at("Camera.type"));
  PinholeIntrinsics k;
  k.fx = f.number({"Camera1.fx", "Camera.fx"}, true);
  k.fy = f.number({"Camera1.fy", "Camera.fy"}, true);
  k.cx = f.number({"Camera1.cx", "Camera.cx"}, true);
  k.cy = f.number({"Camera1.cy", "Camera.cy"}, true);
  k.dist[0] = f.number({"Camera1.k1", "Camera.k1"}, false, 0);
  k.dist[1] = f.number({"Camera1.k2", "Camera.k2"}, false, 0);
  k.dist[2] = f.number({"Camera1.p1", "Camera.p1"}, false, 0);
  k.dist[3] = f.number({"Camera1.p2", "Camera.p2"}, false, 0);
  k.dist[4] = f.number({"Camera1.k3", "Camera.k3"}, false, 0);
  // 65536: far above any RGB-D sensor, and keeps width * height * channels inside int arithmetic.
  k.width = f.integer({"Camera.width"}, require_size, 0, 0, 65536);
  k.height = f.integer({"Camera.height"}, require_size, 0, 0, 65536);
  // Focal lengths and centre now; a size the file does not give is checked once the images are known.
  PinholeIntrinsics probe = k;
  if (probe.width == 0) probe.width = 1;
  if (probe.height == 0) probe.height = 1;
  probe.check(f.where());
  return k;
}

CameraFile readCameraYaml(const std::string& path) {
  const CameraFileReader f = CameraFileReader::load(path);
  CameraFile cf;
  cf.intrinsics = readPinholeIntrinsics(f, /*require_size=*/false);
  if (f.has({"RGBD.DepthMapFactor", "DepthMapFactor"})) {
    const double df = f.number({"RGBD.DepthMapFactor", "DepthMapFactor"}, true);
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
