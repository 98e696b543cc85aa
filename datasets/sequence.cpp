#include "datasets/sequence.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <stdexcept>

#include "core/camera_file.h"
#include "core/error.h"
#include "core/image_io.h"
#include "core/text_parse.h"
#include "core/trajectory_eval.h"

namespace geogs {

DatasetFormat parseDatasetFormat(const std::string& name) {
  std::string s = name;
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (s == "tum") return DatasetFormat::kTum;
  if (s == "replica") return DatasetFormat::kReplica;
  if (s == "sevenscenes" || s == "7scenes" || s == "7-scenes") return DatasetFormat::kSevenScenes;
  throwInputError("dataset format", "format", name, "must be one of tum, replica, sevenscenes");
}

std::string toString(DatasetFormat format) {
  switch (format) {
    case DatasetFormat::kTum: return "tum";
    case DatasetFormat::kReplica: return "replica";
    case DatasetFormat::kSevenScenes: return "sevenscenes";
  }
  return "unknown";
}

void SequenceOptions::Check() const {
  GEOGS_CHECK_OPTION("SequenceOptions", *this, depth_factor, std::isfinite(depth_factor) && depth_factor >= 0,
                     "finite and >= 0 (0 = format default)");
  GEOGS_CHECK_OPTION("SequenceOptions", *this, max_dt, std::isfinite(max_dt) && max_dt > 0, "finite and > 0");
  GEOGS_CHECK_OPTION("SequenceOptions", *this, max_gt_dt, std::isfinite(max_gt_dt) && max_gt_dt > 0,
                     "finite and > 0");
}

double defaultDepthFactor(DatasetFormat format) {
  switch (format) {
    case DatasetFormat::kTum: return 5000.0;      // TUM RGB-D: 5000 units per metre
    case DatasetFormat::kReplica: return 6553.5;  // NICE-SLAM's Replica export: 65535 / 10 m
    case DatasetFormat::kSevenScenes: return 1000.0;  // millimetres
  }
  return 0.0;
}

PinholeIntrinsics defaultIntrinsics(DatasetFormat format, const std::string& dir) {
  PinholeIntrinsics k;
  switch (format) {
    case DatasetFormat::kTum: {
      // TUM RGB-D calibrations (vision.in.tum.de "File Formats" / ORB-SLAM3 TUM1-3.yaml).
      const std::string name = std::filesystem::path(dir).lexically_normal().string();
      if (name.find("freiburg1") != std::string::npos || name.find("fr1") != std::string::npos) {
        k.fx = 517.306408; k.fy = 516.469215; k.cx = 318.643040; k.cy = 255.313989;
        k.dist = {0.262383, -0.953104, -0.005358, 0.002628, 1.163314};
      } else if (name.find("freiburg2") != std::string::npos || name.find("fr2") != std::string::npos) {
        k.fx = 520.908620; k.fy = 521.007327; k.cx = 325.141442; k.cy = 249.701764;
        k.dist = {0.231222, -0.784899, -0.003257, -0.000105, 0.917205};
      } else if (name.find("freiburg3") != std::string::npos || name.find("fr3") != std::string::npos) {
        k.fx = 535.4; k.fy = 539.2; k.cx = 320.1; k.cy = 247.6;  // fr3 images are undistorted
      } else {
        k.fx = 525.0; k.fy = 525.0; k.cx = 319.5; k.cy = 239.5;  // the TUM ROS default
      }
      break;
    }
    case DatasetFormat::kReplica:
      k.width = 1200; k.height = 680; k.fx = 600.0; k.fy = 600.0; k.cx = 599.5; k.cy = 339.5;
      break;
    case DatasetFormat::kSevenScenes:
      k.fx = 585.0; k.fy = 585.0; k.cx = 320.0; k.cy = 240.0;
      break;
  }
  return k;
}

Sequence::Sequence(std::string name, DatasetFormat format, std::string directory, PinholeIntrinsics intrinsics,
                   double depth_factor, std::vector<FrameRecord> records, Trajectory ground_truth)
    : name_(std::move(name)), format_(format), directory_(std::move(directory)), intrinsics_(intrinsics),
      depth_factor_(depth_factor), records_(std::move(records)), raw_ground_truth_(std::move(ground_truth)) {}

Frame Sequence::frame(size_t i) const {
  if (i >= records_.size())
    throw std::out_of_range("Sequence::frame: index " + std::to_string(i) + " >= size " +
                            std::to_string(records_.size()));
  const FrameRecord& r = records_[i];
  Frame f;
  f.index = i;
  f.timestamp = r.timestamp;
  f.rgb_path = r.rgb_path;
  f.depth_path = r.depth_path;
  f.T_world_cam = r.T_world_cam;
  // Both sizes are checked from the file headers before any pixel buffer exists: a corrupt header must
  // not turn into a multi-gigabyte allocation.
  ImageReadLimits limits;
  limits.expected_width = intrinsics_.width;
  limits.expected_height = intrinsics_.height;
  f.rgb = readImageRGB8(r.rgb_path, limits);
  f.depth = readDepthPNG16(r.depth_path, depth_factor_, limits);
  if (f.rgb.width() != intrinsics_.width || f.rgb.height() != intrinsics_.height)
    throwInputError(r.rgb_path, "image size",
                    std::to_string(f.rgb.width()) + "x" + std::to_string(f.rgb.height()),
                    "must equal the camera's " + std::to_string(intrinsics_.width) + "x" +
                        std::to_string(intrinsics_.height));
  if (f.depth.width() != f.rgb.width() || f.depth.height() != f.rgb.height())
    throwInputError(r.depth_path, "depth size",
                    std::to_string(f.depth.width()) + "x" + std::to_string(f.depth.height()),
                    "must equal the RGB size " + std::to_string(f.rgb.width()) + "x" + std::to_string(f.rgb.height()) +
                        " of " + r.rgb_path);
  return f;
}

std::vector<double> Sequence::timestamps() const {
  std::vector<double> t(records_.size());
  for (size_t i = 0; i < records_.size(); ++i) t[i] = records_[i].timestamp;
  return t;
}

Trajectory Sequence::groundTruth() const {
  Trajectory t;
  for (const FrameRecord& r : records_)
    if (r.T_world_cam) t.push_back({r.timestamp, *r.T_world_cam});
  return t;
}

bool Sequence::hasGroundTruth() const {
  return std::any_of(records_.begin(), records_.end(), [](const FrameRecord& r) { return r.T_world_cam.has_value(); });
}

namespace {

struct ListEntry {
  double t;
  std::string file;
};

// TUM rgb.txt / depth.txt: "timestamp filename" lines, '#' comments. Timestamps must be strictly
// increasing and the list non-empty; each listed file must exist.
std::vector<ListEntry> readTumList(const std::string& dir, const std::string& path) {
  std::vector<ListEntry> out;
  forEachDataLine(path, "TUM image list", [&](const DataLine& l) {
    const std::vector<std::string>& f = l.fields;
    const std::string& where = l.where;
    const std::string& line = l.text;
    if (f.size() != 2) throwInputError(where, "expected 'timestamp filename', got " + std::to_string(f.size()) +
                                                  " fields: '" + line + "'");
    const double t = parseFiniteDouble(f[0], where, line);
    if (!out.empty() && !(t > out.back().t))
      throwInputError(where, "timestamp", f[0], "must be greater than the previous entry's (list not sorted): '" +
                                                    line + "'");
    const std::string file = joinPath(dir, f[1]);
    if (!fileExists(file)) throwInputError(where, "listed image does not exist: " + file);
    out.push_back({t, file});
  });
  if (out.empty()) throwInputError(path, "image list is empty");
  return out;
}

// A user-given file (camera file, association file): as given when it exists there (relative paths
// are relative to the working directory, as on any command line), else relative to the sequence folder.
// When it exists in neither place, the path as given is returned: an error then names the file the user
// typed, not the sequence-folder fallback.
std::string resolveUserPath(const std::string& dir, const std::string& path) {
  if (path.empty() || path.front() == '/' || fileExists(path)) return path;
  const std::string in_dir = joinPath(dir, path);
  return fileExists(in_dir) ? in_dir : path;
}

PinholeIntrinsics resolveIntrinsics(DatasetFormat format, const std::string& dir, const SequenceOptions& opt,
                                    const std::string& first_rgb, double* depth_factor) {
  PinholeIntrinsics k = defaultIntrinsics(format, dir);
  std::optional<double> file_df;
  std::string cam_path;
  if (!opt.camera_file.empty()) {
    cam_path = resolveUserPath(dir, opt.camera_file);
    requireFile(cam_path, "SequenceOptions.camera_file");
  } else if (fileExists(joinPath(dir, "camera.yaml"))) {
    cam_path = joinPath(dir, "camera.yaml");
  }
  if (!cam_path.empty()) {
    const CameraFile cf = readCameraYaml(cam_path, opt.camera_file.empty() ? std::vector<std::string>{} : opt.camera_overrides);
    k = cf.intrinsics;
    file_df = cf.depth_factor;
  }
  // The depth scale belongs to the data files: a camera.yaml stored with the data (the synthetic
  // generator writes one) outranks the DepthMapFactor of an external camera_file, which describes a
  // camera setup that may be shared by data in several formats (e.g. synthetic TUM and Replica).
  const std::string own_yaml = joinPath(dir, "camera.yaml");
  if (!opt.camera_file.empty() && fileExists(own_yaml) && cam_path != own_yaml) {
    const CameraFile own = readCameraYaml(own_yaml);
    if (own.depth_factor) file_df = own.depth_factor;
  }
  if (cam_path.empty() && format == DatasetFormat::kSevenScenes && fileExists(joinPath(dir, "camera-intrinsics.txt"))) {
    const std::string kp = joinPath(dir, "camera-intrinsics.txt");
    const std::vector<double> K = readNumbers(kp, 9);
    if (K[1] != 0 || K[3] != 0 || K[6] != 0 || K[7] != 0 || K[8] != 1)
      throwInputError(kp, "K", "[" + std::to_string(K[1]) + " ...]", "must be [fx 0 cx; 0 fy cy; 0 0 1]");
    k.fx = K[0]; k.cx = K[2]; k.fy = K[4]; k.cy = K[5];
  }
  const ImageFileInfo info = readImageInfo(first_rgb);
  if (k.width != 0 && (k.width != info.width || k.height != info.height))
    throwInputError(cam_path.empty() ? first_rgb : cam_path, "camera size",
                    std::to_string(k.width) + "x" + std::to_string(k.height),
                    "must equal the image size " + std::to_string(info.width) + "x" + std::to_string(info.height) +
                        " of " + first_rgb);
  k.width = info.width;
  k.height = info.height;
  k.check(cam_path.empty() ? dir : cam_path);
  *depth_factor = opt.depth_factor > 0 ? opt.depth_factor : (file_df ? *file_df : defaultDepthFactor(format));
  return k;
}

std::string sequenceName(const std::string& dir) {
  std::filesystem::path p = std::filesystem::path(dir).lexically_normal();
  if (p.filename().empty()) p = p.parent_path();
  return p.filename().string();
}

std::unique_ptr<Sequence> openTum(const std::string& dir, const SequenceOptions& opt) {
  std::vector<FrameRecord> recs;
  if (!opt.association_file.empty()) {
    const std::string path = resolveUserPath(dir, opt.association_file);
    forEachDataLine(path, "association file", [&](const DataLine& l) {
      const std::vector<std::string>& f = l.fields;
      const std::string& where = l.where;
      const std::string& line = l.text;
      if (f.size() != 4)
        throwInputError(where, "expected 't_rgb rgb_file t_depth depth_file', got " + std::to_string(f.size()) +
                                   " fields: '" + line + "'");
      FrameRecord r;
      r.timestamp = parseFiniteDouble(f[0], where, line);
      r.depth_timestamp = parseFiniteDouble(f[2], where, line);
      r.rgb_path = joinPath(dir, f[1]);
      r.depth_path = joinPath(dir, f[3]);
      if (!recs.empty() && !(r.timestamp > recs.back().timestamp))
        throwInputError(where, "timestamp", f[0], "must be greater than the previous entry's (not sorted): '" +
                                                      line + "'");
      if (!fileExists(r.rgb_path)) throwInputError(where, "listed RGB image does not exist: " + r.rgb_path);
      if (!fileExists(r.depth_path)) throwInputError(where, "listed depth image does not exist: " + r.depth_path);
      recs.push_back(std::move(r));
    });
    if (recs.empty()) throwInputError(path, "association file lists no frames");
  } else {
    const std::vector<ListEntry> rgb = readTumList(dir, joinPath(dir, "rgb.txt"));
    const std::vector<ListEntry> depth = readTumList(dir, joinPath(dir, "depth.txt"));
    std::vector<double> tr(rgb.size()), td(depth.size());
    for (size_t i = 0; i < rgb.size(); ++i) tr[i] = rgb[i].t;
    for (size_t i = 0; i < depth.size(); ++i) td[i] = depth[i].t;
    const auto matches = associateTimestamps(tr, td, opt.max_dt);
    if (matches.empty())
      throwInputError(joinPath(dir, "rgb.txt"), "no RGB timestamp is within max_dt = " + std::to_string(opt.max_dt) +
                                                    " s of a depth timestamp in depth.txt");
    for (const auto& m : matches) {
      FrameRecord r;
      r.timestamp = rgb[m.first].t;
      r.depth_timestamp = depth[m.second].t;
      r.rgb_path = rgb[m.first].file;
      r.depth_path = depth[m.second].file;
      recs.push_back(std::move(r));
    }
  }
  Trajectory gt;
  const std::string gt_path = joinPath(dir, "groundtruth.txt");
  if (fileExists(gt_path)) {
    gt = readTumTrajectory(gt_path);
    for (FrameRecord& r : recs) {
      Eigen::Isometry3d T;
      if (interpolatePose(gt, r.timestamp, opt.max_gt_dt, &T)) r.T_world_cam = T;
    }
  }
  double df = 0;
  const PinholeIntrinsics k = resolveIntrinsics(DatasetFormat::kTum, dir, opt, recs.front().rgb_path, &df);
  return std::make_unique<Sequence>(sequenceName(dir), DatasetFormat::kTum, dir, k, df, std::move(recs),
                                    std::move(gt));
}

// Frame rate of datasets without timestamps (Replica renders, 7-Scenes Kinect): 30 Hz.
constexpr double kImplicitFps = 30.0;

// prefix + 6-digit zero-padded index (the Replica and 7-Scenes naming).
std::string numbered(const std::string& prefix, size_t i, const std::string& suffix) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%06zu", i);
  return prefix + buf + suffix;
}

std::unique_ptr<Sequence> openReplica(const std::string& dir, const SequenceOptions& opt) {
  const std::string results = joinPath(dir, "results");
  requireDirectory(results, "Replica results/ folder");
  const std::string traj_path = joinPath(dir, "traj.txt");
  std::vector<FrameRecord> recs;
  // Frames are frame000000.jpg, frame000001.jpg, ... until the first missing index.
  for (size_t i = 0;; ++i) {
    std::string rgb = joinPath(results, numbered("frame", i, ".jpg"));
    if (!fileExists(rgb)) {
      const std::string png = joinPath(results, numbered("frame", i, ".png"));
      if (!fileExists(png)) break;
      rgb = png;
    }
    FrameRecord r;
    r.timestamp = r.depth_timestamp = static_cast<double>(i) / kImplicitFps;
    r.rgb_path = rgb;
    r.depth_path = joinPath(results, numbered("depth", i, ".png"));
    if (!fileExists(r.depth_path)) throwInputError(r.depth_path, "depth image of frame " + std::to_string(i) +
                                                                     " does not exist (RGB " + rgb + " does)");
    recs.push_back(std::move(r));
  }
  if (recs.empty()) throwInputError(results, "no frames (expected results/frame000000.jpg)");
  Trajectory gt;
  if (fileExists(traj_path)) {
    size_t k = 0;
    forEachDataLine(traj_path, "trajectory file", [&](const DataLine& l) {
      const std::vector<std::string>& f = l.fields;
      const std::string& where = l.where;
      const std::string& line = l.text;
      if (f.size() != 16)
        throwInputError(where, "expected 16 numbers (row-major 4x4 T_world_cam), got " + std::to_string(f.size()) +
                                   ": '" + line + "'");
      double m[16];
      for (int j = 0; j < 16; ++j) m[j] = parseFiniteDouble(f[static_cast<size_t>(j)], where, line);
      if (k >= recs.size())
        throwInputError(where, "traj.txt has more poses than the " + std::to_string(recs.size()) + " frames in results/");
      recs[k].T_world_cam = isometryFromRowMajor(m, where);
      gt.push_back({recs[k].timestamp, *recs[k].T_world_cam});
      ++k;
    });
    if (k != recs.size())
      throwInputError(traj_path, "pose count", k, "must equal the frame count " + std::to_string(recs.size()));
  }
  double df = 0;
  const PinholeIntrinsics K = resolveIntrinsics(DatasetFormat::kReplica, dir, opt, recs.front().rgb_path, &df);
  return std::make_unique<Sequence>(sequenceName(dir), DatasetFormat::kReplica, dir, K, df, std::move(recs),
                                    std::move(gt));
}

std::unique_ptr<Sequence> openSevenScenes(const std::string& dir, const SequenceOptions& opt) {
  std::vector<FrameRecord> recs;
  Trajectory gt;
  for (size_t i = 0;; ++i) {
    const std::string stem = joinPath(dir, numbered("frame-", i, ""));
    std::string rgb = stem + ".color.jpg";
    if (!fileExists(rgb)) {
      if (!fileExists(stem + ".color.png")) break;
      rgb = stem + ".color.png";
    }
    FrameRecord r;
    r.timestamp = r.depth_timestamp = static_cast<double>(i) / kImplicitFps;
    r.rgb_path = rgb;
    r.depth_path = stem + ".depth.png";
    if (!fileExists(r.depth_path)) throwInputError(r.depth_path, "depth image of frame " + std::to_string(i) +
                                                                     " does not exist (RGB " + rgb + " does)");
    const std::string pose = stem + ".pose.txt";
    if (fileExists(pose)) {
      const std::vector<double> m = readNumbers(pose, 16);
      r.T_world_cam = isometryFromRowMajor(m.data(), pose);
      gt.push_back({r.timestamp, *r.T_world_cam});
    } else if (!gt.empty()) {
      throwInputError(pose, "pose file missing while earlier frames have one");
    }
    recs.push_back(std::move(r));
  }
  if (recs.empty()) throwInputError(dir, "no 7-Scenes frames (expected frame-000000.color.jpg)");
  double df = 0;
  const PinholeIntrinsics K = resolveIntrinsics(DatasetFormat::kSevenScenes, dir, opt, recs.front().rgb_path, &df);
  return std::make_unique<Sequence>(sequenceName(dir), DatasetFormat::kSevenScenes, dir, K, df, std::move(recs),
                                    std::move(gt));
}

}  // namespace

std::unique_ptr<Sequence> openSequence(DatasetFormat format, const std::string& dir, const SequenceOptions& options) {
  options.Check();
  requireDirectory(dir, toString(format) + " sequence");
  switch (format) {
    case DatasetFormat::kTum: return openTum(dir, options);
    case DatasetFormat::kReplica: return openReplica(dir, options);
    case DatasetFormat::kSevenScenes: return openSevenScenes(dir, options);
  }
  throwInputError(dir, "unknown dataset format");
}

std::unique_ptr<Sequence> openSequence(const std::string& format, const std::string& dir,
                                       const SequenceOptions& options) {
  return openSequence(parseDatasetFormat(format), dir, options);
}

}  // namespace geogs
