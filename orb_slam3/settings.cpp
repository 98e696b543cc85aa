#include "orb_slam3/settings.h"

#include <cmath>
#include <fstream>
#include <limits>
#include <optional>
#include <sstream>

#include "core/camera_yaml.h"
#include "core/error.h"
#include "core/text_parse.h"

namespace geogs::orb {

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
  // The one camera-file reader (core/camera_yaml.h): the keys checked, OpenCV's dialect, the value rules.
  const CameraFileReader f(yaml_text, where);
  OrbSlamSettings s;
  s.source = where;
  if (const std::optional<std::string> version = f.text("File.version"); version && *version != "1.0")
    throwInputError(f.at("File.version"), "File.version", *version, "must be \"1.0\" (ORB-SLAM3 settings format)");
  s.camera = readPinholeIntrinsics(f, /*require_size=*/true);
  s.fps = f.number({"Camera.fps"}, false, s.fps);
  s.rgb = f.integer({"Camera.RGB"}, false, 1, 0, 1) != 0;
  s.th_depth_factor = f.number({"Stereo.ThDepth", "ThDepth"}, true);
  // ORB-SLAM3 RGB-D files give the baseline as Stereo.b; ORB-SLAM2 files give bf = b * fx.
  if (f.has({"Stereo.b"})) {
    s.baseline_m = f.number({"Stereo.b"}, true);
  } else if (f.has({"Camera.bf"})) {
    s.baseline_m = f.number({"Camera.bf"}, true) / s.camera.fx;
  } else {
    throwInputError(where, "missing required key 'Stereo.b' (or ORB-SLAM2 'Camera.bf')");
  }
  s.depth_map_factor = f.number({"RGBD.DepthMapFactor", "DepthMapFactor"}, false, 1.0);
  s.depth_noise_coeff = f.number({"RGBD.DepthNoiseCoeff"}, false, 0.0);
  s.dense_depth_weight = f.number({"Tracking.DenseDepthWeight"}, false, 0.0);
  s.rolling_shutter_readout = f.number({"Camera1.RollingShutterReadout"}, false, 0.0);
  // Ranges are Check()'s (it names the rule); here only "an integer".
  constexpr int kAny = std::numeric_limits<int>::max();
  s.n_features = f.integer({"ORBextractor.nFeatures"}, true, 0, -kAny, kAny);
  s.scale_factor = f.number({"ORBextractor.scaleFactor"}, true);
  s.n_levels = f.integer({"ORBextractor.nLevels"}, true, 0, -kAny, kAny);
  s.ini_th_fast = f.integer({"ORBextractor.iniThFAST"}, true, 0, -kAny, kAny);
  s.min_th_fast = f.integer({"ORBextractor.minThFAST"}, true, 0, -kAny, kAny);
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

std::string orbSlamSettingsToYaml(const OrbSlamSettings& s, const std::string& header) {
  std::ostringstream o;
  o << "%YAML:1.0\n" << header;
  o << "File.version: \"1.0\"\n"
    << "Camera.type: \"PinHole\"\n";
  const PinholeIntrinsics& k = s.camera;
  o << "Camera1.fx: " << exactDoubleText(k.fx) << "\nCamera1.fy: " << exactDoubleText(k.fy) << "\nCamera1.cx: " << exactDoubleText(k.cx)
    << "\nCamera1.cy: " << exactDoubleText(k.cy) << "\n";
  const char* dist_keys[5] = {"Camera1.k1", "Camera1.k2", "Camera1.p1", "Camera1.p2", "Camera1.k3"};
  for (int i = 0; i < 5; ++i) o << dist_keys[i] << ": " << exactDoubleText(k.dist[static_cast<size_t>(i)]) << "\n";
  o << "Camera.width: " << k.width << "\nCamera.height: " << k.height << "\n"
    << "Camera.fps: " << exactDoubleText(s.fps) << "\n"
    << "Camera.RGB: " << (s.rgb ? 1 : 0) << "\n"
    << "Camera1.RollingShutterReadout: " << exactDoubleText(s.rolling_shutter_readout) << "\n"
    << "Stereo.ThDepth: " << exactDoubleText(s.th_depth_factor) << "\n"
    << "Stereo.b: " << exactDoubleText(s.baseline_m) << "\n"
    << "RGBD.DepthMapFactor: " << exactDoubleText(s.depth_map_factor) << "\n"
    << "RGBD.DepthNoiseCoeff: " << exactDoubleText(s.depth_noise_coeff) << "\n"
    << "Tracking.DenseDepthWeight: " << exactDoubleText(s.dense_depth_weight) << "\n"
    << "ORBextractor.nFeatures: " << s.n_features << "\n"
    << "ORBextractor.scaleFactor: " << exactDoubleText(s.scale_factor) << "\n"
    << "ORBextractor.nLevels: " << s.n_levels << "\n"
    << "ORBextractor.iniThFAST: " << s.ini_th_fast << "\n"
    << "ORBextractor.minThFAST: " << s.min_th_fast << "\n";
  return o.str();
}

}  // namespace geogs::orb
