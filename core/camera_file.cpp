#include "core/camera_file.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/option_table.h"
#include "core/text_parse.h"

namespace geogs {
namespace {

/// Keys or namespaces (ending in '.') that configure what this project does not have and change nothing it
/// computes: accepted and ignored.
const std::vector<std::string_view> kIgnored = {"Viewer.", "System.SaveAtlasToFile", "System.LoadAtlasFromFile"};
/// ORB-SLAM3 keys or namespaces that change its results and that this project does not implement: a calibration
/// that relies on them would silently run differently here.
const std::vector<std::string_view> kUnsupported = {"Camera.newWidth", "Camera.newHeight", "Camera.imageScale",
                                                    "System.thFarPoints", "Camera2.", "IMU.", "Stereo.T_c1_c2",
                                                    "Camera1.k4"};

FlatFileRules rulesFor(CameraFileUse use) {
  FlatFileRules r{kIgnored, kUnsupported, {{"Camera1.fx"}, {"Camera1.fy"}, {"Camera1.cx"}, {"Camera1.cy"}}};
  if (use == CameraFileUse::kTracking)
    r.required.insert(r.required.end(),
                      {{"Camera.width"}, {"Camera.height"}, {"Stereo.ThDepth"}, {"Stereo.b", "Camera.bf"},
                       {"ORBextractor.nFeatures"}, {"ORBextractor.scaleFactor"}, {"ORBextractor.nLevels"},
                       {"ORBextractor.iniThFAST"}, {"ORBextractor.minThFAST"}});
  return r;
}

}  // namespace

void bindCameraFileOptions(OptionTable& t, CameraFileOptions& o) {
  t.addString("File.version", o.file_version, "settings format version", [](const std::string& v, const std::string& at,
                                                                           const std::string& name) {
    if (v != "1.0") throwInputError(at, name, v, "must be \"1.0\" (ORB-SLAM3 settings format)");
  });
  t.addString("Camera.type", o.camera_type, "camera model", [](const std::string& v, const std::string& at,
                                                             const std::string& name) {
    if (v != "PinHole")
      throwInputError(at, name, v,
                      "must be \"PinHole\" (RGB-D tracking has no KannalaBrandt8 / fisheye or Rectified stereo model)");
  });
  PinholeIntrinsics& k = o.camera;
  t.addDouble("Camera1.fx", k.fx, "focal length x (px)").alias("Camera.fx");
  t.addDouble("Camera1.fy", k.fy, "focal length y (px)").alias("Camera.fy");
  t.addDouble("Camera1.cx", k.cx, "principal point x (px)").alias("Camera.cx");
  t.addDouble("Camera1.cy", k.cy, "principal point y (px)").alias("Camera.cy");
  const char* dist[5] = {"k1", "k2", "p1", "p2", "k3"};
  for (size_t i = 0; i < 5; ++i)
    t.addDouble(std::string("Camera1.") + dist[i], k.dist[i], std::string("distortion ") + dist[i] + " (OpenCV model)")
        .alias(std::string("Camera.") + dist[i]);
  t.addInt("Camera.width", k.width, "image width (px; 0: the images')").acceptIntegralReal();
  t.addInt("Camera.height", k.height, "image height (px; 0: the images')").acceptIntegralReal();
  t.addDouble("Camera.fps", o.fps, "frame rate: the most frames between keyframes");
  t.addCustom(
       "Camera.RGB", "integer",
       [&o](const std::string& text, const std::string& at, const std::string& name) {
         o.rgb = parseOptionInteger(text, at, name, 0, 1, /*integral_real=*/true) != 0;
       },
       [&o] { return std::string(o.rgb ? "1" : "0"); }, "1: images arrive R,G,B (informational)");
  t.addDouble("Camera1.RollingShutterReadout", o.rolling_shutter_readout,
              "rolling-shutter readout time, first to last row (s; 0: global shutter)");
  t.addDouble("Stereo.ThDepth", o.th_depth_factor, "close/far depth threshold (baselines)").alias("ThDepth");
  // ORB-SLAM2 files give bf = b * fx: read before Stereo.b, which wins when both are given.
  t.addCustom(
       "Camera.bf", "number",
       [&o](const std::string& text, const std::string& at, const std::string& name) {
         o.baseline_m = parseOptionNumber(text, at, name) / o.camera.fx;
       },
       [&o] { return exactDoubleText(o.bf()); }, "ORB-SLAM2: baseline times fx (read as Stereo.b = bf / fx)")
      .inputOnly();
  t.addDouble("Stereo.b", o.baseline_m, "virtual stereo baseline (m)");
  t.addDouble("RGBD.DepthMapFactor", o.depth_map_factor,
              "raw depth units per metre (0: the dataset format's default)")
      .alias("DepthMapFactor");
  t.addDouble("RGBD.DepthNoiseCoeff", o.depth_noise_coeff,
              "depth noise k of sigma_z = k z^2 (1/m): > 0 selects the disparity residual, 0 ORB-SLAM's u_r");
  t.addDouble("Tracking.DenseDepthWeight", o.dense_depth_weight,
              "weight of the dense point-to-plane depth term in pose optimisation (0: off)");
  t.addInt("ORBextractor.nFeatures", o.n_features, "ORB features per image");
  t.addDouble("ORBextractor.scaleFactor", o.scale_factor, "scale between pyramid levels");
  t.addInt("ORBextractor.nLevels", o.n_levels, "pyramid levels");
  t.addInt("ORBextractor.iniThFAST", o.ini_th_fast, "FAST threshold");
  t.addInt("ORBextractor.minThFAST", o.min_th_fast, "FAST threshold where a cell finds nothing");
}

bool isCameraFileKey(const std::string& name) {
  CameraFileOptions o;
  OptionTable t;
  bindCameraFileOptions(t, o);
  return t.find(name) != nullptr;
}

void CameraFileOptions::Check(CameraFileUse use) const {
  const std::string w = source.empty() ? std::string("CameraFileOptions") : source;
  // 65536: far above any RGB-D sensor, and keeps width * height * channels inside int arithmetic.
  if (camera.width < 0 || camera.width > 65536)
    throwInputError(w, "Camera.width", camera.width, "must be an integer in [0, 65536]");
  if (camera.height < 0 || camera.height > 65536)
    throwInputError(w, "Camera.height", camera.height, "must be an integer in [0, 65536]");
  if (!(depth_map_factor >= 0 && std::isfinite(depth_map_factor)))
    throwInputError(w, "RGBD.DepthMapFactor", depth_map_factor, "must be > 0 (raw depth units per metre)");
  if (use == CameraFileUse::kIntrinsics) {
    // Focal lengths and centre now; a size the file does not give is checked once the images are known.
    PinholeIntrinsics probe = camera;
    if (probe.width == 0) probe.width = 1;
    if (probe.height == 0) probe.height = 1;
    probe.check(w);
    return;
  }
  camera.check(w + " (Camera1)");
  if (!(fps > 0 && fps <= 1000)) throwInputError(w, "Camera.fps", fps, "must be in (0, 1000]");
  if (!(std::isfinite(baseline_m) && baseline_m > 0))
    throwInputError(w, "Stereo.b", baseline_m, "must be > 0 (virtual stereo baseline, m)");
  if (!(th_depth_factor > 0)) throwInputError(w, "Stereo.ThDepth", th_depth_factor, "must be > 0");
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

CameraFileOptions parseCameraFile(const std::string& text, const std::string& where, CameraFileUse use,
                                  const std::vector<std::string>& overrides) {
  CameraFileOptions o;
  o.source = where;
  OptionTable table;
  bindCameraFileOptions(table, o);
  std::set<std::string> given = readFlatYaml(table, text, where, rulesFor(use));
  const std::set<std::string> set_keys = table.assign(overrides, "command line (--set)");
  given.insert(set_keys.begin(), set_keys.end());
  // A depth factor that is given must be one (0 in the options means "not given").
  if (given.count("RGBD.DepthMapFactor") && !(o.depth_map_factor > 0))
    throwInputError(where, "RGBD.DepthMapFactor", o.depth_map_factor, "must be > 0 (raw depth units per metre)");
  o.Check(use);
  return o;
}

CameraFileOptions loadCameraFile(const std::string& path, CameraFileUse use,
                                 const std::vector<std::string>& overrides) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) throwInputError(path, "is a directory, not a camera file");
  std::ifstream in(path, std::ios::binary);
  if (!in) throwInputError(path, "cannot open camera file (missing or unreadable)");
  std::stringstream text;
  text << in.rdbuf();
  if (in.bad()) throwInputError(path, "read error");
  return parseCameraFile(text.str(), path, use, overrides);
}

std::string cameraFileToYaml(const CameraFileOptions& options, const std::string& header) {
  CameraFileOptions copy = options;
  OptionTable table;
  bindCameraFileOptions(table, copy);
  return "%YAML:1.0\n" + header + writeFlatYaml(table);
}

std::string describeCameraFileKeys() {
  CameraFileOptions defaults;
  OptionTable table;
  bindCameraFileOptions(table, defaults);
  return describeOptions(table);
}

CameraFile readCameraYaml(const std::string& path, const std::vector<std::string>& overrides) {
  const CameraFileOptions o = loadCameraFile(path, CameraFileUse::kIntrinsics, overrides);
  CameraFile cf;
  cf.intrinsics = o.camera;
  if (o.depth_map_factor > 0) cf.depth_factor = o.depth_map_factor;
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
