#include "datasets/synthetic_dataset.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <fstream>
#include <mutex>

#include "core/atomic_file.h"
#include "core/camera_file.h"
#include "core/error.h"
#include "core/image_io.h"
#include "core/text_parse.h"
#include "core/trajectory_io.h"

namespace geogs {

void DepthNoiseOptions::Check() const {
  GEOGS_CHECK_OPTION("DepthNoiseOptions", *this, sigma, std::isfinite(sigma) && sigma >= 0 && sigma < 1,
                     "in [0, 1) 1/m");
  GEOGS_CHECK_OPTION("DepthNoiseOptions", *this, min_range, std::isfinite(min_range) && min_range >= 0, ">= 0");
  GEOGS_CHECK_OPTION("DepthNoiseOptions", *this, max_range, std::isfinite(max_range) && max_range > min_range,
                     "> min_range");
  GEOGS_CHECK_OPTION("DepthNoiseOptions", *this, min_cos_incidence, min_cos_incidence >= 0 && min_cos_incidence < 1,
                     "in [0, 1)");
  GEOGS_CHECK_OPTION("DepthNoiseOptions", *this, edge_fraction, edge_fraction > 0 && edge_fraction < 1, "in (0, 1)");
  // The blob model covers at most 0.323 of the pixels (one disc per 8x8 cell).
  GEOGS_CHECK_OPTION("DepthNoiseOptions", *this, dropout_fraction, dropout_fraction >= 0 && dropout_fraction <= 0.3,
                     "in [0, 0.3]");
}

void SyntheticOptions::Check() const {
  if (out_dir.empty()) throwInputError("SyntheticOptions", "out_dir", "''", "must name an output directory");
  GEOGS_CHECK_OPTION("SyntheticOptions", *this, frames, frames >= 1 && frames <= 100000, "in [1, 100000]");
  GEOGS_CHECK_OPTION("SyntheticOptions", *this, width, width >= 16 && width <= 8192, "in [16, 8192]");
  GEOGS_CHECK_OPTION("SyntheticOptions", *this, height, height >= 16 && height <= 8192, "in [16, 8192]");
  GEOGS_CHECK_OPTION("SyntheticOptions", *this, focal, std::isfinite(focal) && focal >= 0, "finite and >= 0");
  GEOGS_CHECK_OPTION("SyntheticOptions", *this, supersample, supersample >= 1 && supersample <= 8, "in [1, 8]");
  GEOGS_CHECK_OPTION("SyntheticOptions", *this, jpeg_quality, jpeg_quality >= 1 && jpeg_quality <= 100, "in [1, 100]");
  GEOGS_CHECK_OPTION("SyntheticOptions", *this, first_timestamp, std::isfinite(first_timestamp) && first_timestamp >= 0,
                     "finite and >= 0");
  GEOGS_CHECK_OPTION("SyntheticOptions", *this, clearance, std::isfinite(clearance) && clearance >= 0, ">= 0");
  GEOGS_CHECK_OPTION("SyntheticOptions", *this, depth_focal, std::isfinite(depth_focal) && depth_focal >= 0,
                     "finite and >= 0");
  if (!(depth_offset.allFinite() && depth_offset.norm() <= 0.5))
    throwInputError("SyntheticOptions", "depth_offset", depth_offset.norm(), "must be finite, at most 0.5 m long");
  GEOGS_CHECK_OPTION("SyntheticOptions", *this, rolling_shutter_readout,
                     rolling_shutter_readout >= 0 && rolling_shutter_readout * motion.fps <= 1.0,
                     "in [0, 1 / fps] seconds (0 = global shutter)");
  motion.Check();
  room.Check();
  noise.Check();
}

PinholeIntrinsics syntheticIntrinsics(const SyntheticOptions& o) {
  PinholeIntrinsics k;
  k.width = o.width;
  k.height = o.height;
  k.fx = k.fy = o.focal > 0 ? o.focal : 525.0 * o.width / 640.0;
  // Principal point at the image centre (pixel (0,0) covers [0,1)^2, so its centre is 0.5).
  k.cx = 0.5 * o.width - 0.5;
  k.cy = 0.5 * o.height - 0.5;
  return k;
}

PinholeIntrinsics syntheticDepthIntrinsics(const SyntheticOptions& o) {
  PinholeIntrinsics k = syntheticIntrinsics(o);
  if (o.unregistered_depth) k.fx = k.fy = o.depth_focal > 0 ? o.depth_focal : 585.0 * o.width / 640.0;
  return k;
}

namespace {

// sRGB transfer function (IEC 61966-2-1) through a lookup table on [0, 1].
struct SrgbLut {
  static constexpr int kSize = 4096;
  uint8_t v[kSize + 1];
  SrgbLut() {
    for (int i = 0; i <= kSize; ++i) {
      const double c = static_cast<double>(i) / kSize;
      const double s = c <= 0.0031308 ? 12.92 * c : 1.055 * std::pow(c, 1.0 / 2.4) - 0.055;
      v[i] = static_cast<uint8_t>(std::lround(std::clamp(s, 0.0, 1.0) * 255.0));
    }
  }
  uint8_t operator()(float c) const {
    const float x = std::clamp(c, 0.0f, 1.0f);
    return v[static_cast<int>(x * kSize + 0.5f)];
  }
};
const SrgbLut& srgb() {
  static const SrgbLut lut;
  return lut;
}

// Deterministic normal deviates (Box-Muller on a SplitMix64 stream): std::normal_distribution is
// implementation-defined, which would make datasets differ between standard libraries.
struct SplitMix64 {
  uint64_t s;
  uint64_t next() {
    uint64_t z = (s += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  double uniform() { return (static_cast<double>(next() >> 11) + 0.5) * (1.0 / 9007199254740992.0); }  // (0,1)
  double normal() {
    const double u1 = uniform(), u2 = uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
  }
};

}  // namespace

void renderView(const SyntheticRoom& room, const PinholeIntrinsics& K, const Eigen::Isometry3d& T_world_cam,
                int supersample, ImageRGB8* rgb, ImageF* depth, ImageF* cos_incidence,
                const std::vector<Eigen::Isometry3d>* row_poses) {
  const int W = K.width, H = K.height;
  if (row_poses && row_poses->size() != static_cast<size_t>(H))
    throwInputError("renderView", "row_poses.size()", row_poses->size(), "must equal the image height " + std::to_string(H));
  *rgb = ImageRGB8(W, H, 3);
  *depth = ImageF(W, H, 1, 0.0f);
  *cos_incidence = ImageF(W, H, 1, 0.0f);
  const SrgbLut& lut = srgb();
  const double inv_f = 1.0 / K.meanFocal();
  const int ss = supersample;
  for (int y = 0; y < H; ++y) {
    const Eigen::Isometry3d& T_row = row_poses ? (*row_poses)[static_cast<size_t>(y)] : T_world_cam;
    const Eigen::Matrix3d R = T_row.linear();
    const Eigen::Vector3d o = T_row.translation();
    for (int x = 0; x < W; ++x) {
      Eigen::Vector3f acc = Eigen::Vector3f::Zero();
      for (int sy = 0; sy < ss; ++sy) {
        for (int sx = 0; sx < ss; ++sx) {
          // Sub-pixel sample positions on a regular grid; with ss = 1 the pixel centre (x, y).
          const double px = x + (sx + 0.5) / ss - 0.5, py = y + (sy + 0.5) / ss - 0.5;
          // Ray with camera-frame direction (.., .., 1): its parameter t is the depth z.
          const Eigen::Vector3d d_cam((px - K.cx) / K.fx, (py - K.cy) / K.fy, 1.0);
          const Eigen::Vector3d d = R * d_cam;
          RayHit hit;
          if (!room.intersect(o, d, 1e-6, 1e6, &hit)) continue;
          const double dist = hit.t * d.norm();
          const double cosi = std::abs(hit.normal.dot(d)) / d.norm();
          // World size of one (sub-)pixel on the surface, stretched at grazing incidence (capped
          // at 1/0.15 so that grazing floors keep some detail instead of going flat).
          const double footprint = dist * inv_f / (ss * std::max(cosi, 0.15));
          acc += room.shade(hit, footprint);
          // With an odd grid the middle sample is the pixel centre: it gives the depth.
          if (ss % 2 == 1 && sx == ss / 2 && sy == ss / 2) {
            depth->at(x, y) = static_cast<float>(hit.t);
            cos_incidence->at(x, y) = static_cast<float>(cosi);
          }
        }
      }
      acc /= static_cast<float>(ss * ss);
      for (int c = 0; c < 3; ++c) rgb->at(x, y, c) = lut(acc[c]);
    }
  }
  // With an even supersampling grid no sample sits exactly at the pixel centre: cast it separately
  // so that depth is always the exact pixel-centre depth.
  if (ss % 2 == 0) {
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        const Eigen::Isometry3d& T_row = row_poses ? (*row_poses)[static_cast<size_t>(y)] : T_world_cam;
        const Eigen::Matrix3d R = T_row.linear();
        const Eigen::Vector3d o = T_row.translation();
        const Eigen::Vector3d d = R * Eigen::Vector3d((x - K.cx) / K.fx, (y - K.cy) / K.fy, 1.0);
        RayHit hit;
        if (!room.intersect(o, d, 1e-6, 1e6, &hit)) {
          depth->at(x, y) = 0.0f;
          continue;
        }
        depth->at(x, y) = static_cast<float>(hit.t);
        cos_incidence->at(x, y) = static_cast<float>(std::abs(hit.normal.dot(d)) / d.norm());
      }
  }
}

void applyDepthNoise(const DepthNoiseOptions& o, const ImageF& cosi, uint64_t seed, int frame, ImageF* depth) {
  o.Check();
  const int W = depth->width(), H = depth->height();
  SplitMix64 rng{seed * 0x9E3779B97F4A7C15ull + static_cast<uint64_t>(frame) * 0xD1B54A32D192ED03ull + 1};
  if (o.holes) {
    const ImageF z = *depth;
    // Blob dropouts: the image is cut into 8x8 cells; a cell holds a hole with probability p, a disc
    // of radius r ~ U[1.5, 3.5] px centred so that it stays inside the cell. E[pi r^2] = pi *
    // (3.5^3 - 1.5^3) / (3 * 2) = 20.7 px, i.e. 0.323 of a cell, so p = dropout_fraction / 0.323.
    constexpr int kCell = 8;
    constexpr double kMeanDiscFraction = M_PI * (3.5 * 3.5 * 3.5 - 1.5 * 1.5 * 1.5) / 6.0 / (kCell * kCell);
    const int gw = (W + kCell - 1) / kCell, gh = (H + kCell - 1) / kCell;
    struct Blob {
      bool on;
      double cx, cy, r;
    };
    std::vector<Blob> blobs(static_cast<size_t>(gw) * gh);
    const double p_hole = o.dropout_fraction / kMeanDiscFraction;
    for (Blob& b : blobs) {
      b.on = rng.uniform() < p_hole;
      b.r = 1.5 + 2.0 * rng.uniform();
      b.cx = b.r + (kCell - 2 * b.r) * rng.uniform();
      b.cy = b.r + (kCell - 2 * b.r) * rng.uniform();
    }
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        float& d = depth->at(x, y);
        const double zc = z.at(x, y);
        if (zc <= 0) continue;
        bool drop = zc < o.min_range || zc > o.max_range || static_cast<double>(cosi.at(x, y)) < o.min_cos_incidence;
        const float thr = static_cast<float>(zc * (1.0 - o.edge_fraction));
        if (!drop)
          drop = (x > 0 && z.at(x - 1, y) < thr) || (x + 1 < W && z.at(x + 1, y) < thr) ||
                 (y > 0 && z.at(x, y - 1) < thr) || (y + 1 < H && z.at(x, y + 1) < thr);
        if (!drop) {
          const Blob& b = blobs[static_cast<size_t>(y / kCell) * gw + x / kCell];
          const double dx = x % kCell + 0.5 - b.cx, dy = y % kCell + 0.5 - b.cy;
          drop = b.on && dx * dx + dy * dy <= b.r * b.r;
        }
        if (drop) d = 0.0f;
      }
  }
  if (o.sigma > 0) {
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        float& d = depth->at(x, y);
        if (d <= 0) continue;
        const double z = d;
        const double noisy = z + o.sigma * z * z * rng.normal();
        d = static_cast<float>(std::max(noisy, 1e-3));
      }
  }
}

namespace {

std::string stampName(double t) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.6f", t);
  return buf;
}
std::string index6(int i) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%06d", i);
  return buf;
}
std::string matrixRowMajor(const Eigen::Isometry3d& T, const char* sep_row) {
  std::string s;
  char buf[64];
  const Eigen::Matrix4d M = T.matrix();
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) {
      std::snprintf(buf, sizeof(buf), "%.12e", M(r, c));
      s += buf;
      if (c < 3) s += ' ';
    }
    s += (r < 3) ? sep_row : "";
  }
  return s;
}
void writeText(const std::string& path, const std::string& text) {
  writeFileAtomically(path, [&](std::ostream& out) { out << text; });
}

}  // namespace

namespace {
/// The camera's pose `frac` frames after frame i (|frac| <= 1), interpolated on SE(3) between frame i and its
/// neighbour on that side (extrapolated from the other neighbour at the ends of the path):
/// R = R_a Exp(t Log(R_a^T R_b)), p = p_a + t (p_b - p_a).
Eigen::Isometry3d poseAlongPath(const std::vector<Eigen::Isometry3d>& path, int i, double frac) {
  const int n = static_cast<int>(path.size());
  if (n < 2 || frac == 0) return path[static_cast<size_t>(i)];
  int a = frac > 0 ? i : i - 1;
  a = std::clamp(a, 0, n - 2);
  const double t = static_cast<double>(i - a) + frac;  // position between a and a + 1, in frames
  const Eigen::Isometry3d& A = path[static_cast<size_t>(a)];
  const Eigen::Isometry3d& B = path[static_cast<size_t>(a + 1)];
  const Eigen::AngleAxisd d(A.linear().transpose() * B.linear());
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = A.linear() * Eigen::AngleAxisd(t * d.angle(), d.axis()).toRotationMatrix();
  T.translation() = A.translation() + t * (B.translation() - A.translation());
  return T;
}
}  // namespace

SyntheticResult generateSyntheticSequence(const SyntheticOptions& opt) {
  opt.Check();
  const auto t_start = std::chrono::steady_clock::now();
  SyntheticResult res;
  const PinholeIntrinsics K_colour = syntheticIntrinsics(opt);
  res.intrinsics = syntheticDepthIntrinsics(opt);
  const PinholeIntrinsics& K = res.intrinsics;  // what camera.yaml describes
  res.T_world_cam = generateMotion(opt.motion, opt.frames, opt.room.size, opt.seed);
  // T_depth_colour: the colour camera's pose in the depth camera's frame (identity when registered).
  Eigen::Isometry3d T_depth_colour = Eigen::Isometry3d::Identity();
  if (opt.unregistered_depth) T_depth_colour.translation() = -opt.depth_offset;
  SyntheticRoom room(opt.room, opt.seed);
  std::vector<Eigen::Vector3d> eyes;
  for (const auto& T : res.T_world_cam) eyes.push_back(T.translation());
  res.removed_objects = room.clearAround(eyes, opt.clearance);
  for (int i = 0; i < opt.frames; ++i) res.timestamps.push_back(opt.first_timestamp + i / opt.motion.fps);

  const double depth_factor = defaultDepthFactor(opt.format);
  const std::string& out = opt.out_dir;
  if (directoryExists(out) && !std::filesystem::is_empty(out)) {
    if (!opt.overwrite)
      throwInputError(out, "output directory is not empty (pass overwrite / --overwrite to replace a dataset)");
    std::error_code ec;
    for (const char* sub : {"rgb", "depth", "results"}) std::filesystem::remove_all(joinPath(out, sub), ec);
    for (const auto& entry : std::filesystem::directory_iterator(out)) {
      const std::string name = entry.path().filename().string();
      const bool index = name == "rgb.txt" || name == "depth.txt" || name == "groundtruth.txt" ||
                         name == "associations.txt" || name == "traj.txt" || name == "camera.yaml" ||
                         name == "camera-intrinsics.txt" || name == "synthetic.txt";
      if (index || (name.rfind("frame-", 0) == 0 && entry.is_regular_file())) std::filesystem::remove(entry.path(), ec);
    }
  }
  makeDirectories(out);
  if (opt.format == DatasetFormat::kTum) {
    makeDirectories(joinPath(out, "rgb"));
    makeDirectories(joinPath(out, "depth"));
  } else if (opt.format == DatasetFormat::kReplica) {
    makeDirectories(joinPath(out, "results"));
  }
  auto rgbPath = [&](int i) {
    switch (opt.format) {
      case DatasetFormat::kTum: return joinPath(out, "rgb/" + stampName(res.timestamps[static_cast<size_t>(i)]) + ".png");
      case DatasetFormat::kReplica: return joinPath(out, "results/frame" + index6(i) + ".jpg");
      case DatasetFormat::kSevenScenes: return joinPath(out, "frame-" + index6(i) + ".color.jpg");
    }
    return std::string();
  };
  auto depthPath = [&](int i) {
    switch (opt.format) {
      case DatasetFormat::kTum: return joinPath(out, "depth/" + stampName(res.timestamps[static_cast<size_t>(i)]) + ".png");
      case DatasetFormat::kReplica: return joinPath(out, "results/depth" + index6(i) + ".png");
      case DatasetFormat::kSevenScenes: return joinPath(out, "frame-" + index6(i) + ".depth.png");
    }
    return std::string();
  };

  // Frames are independent: render and write them in parallel. Exceptions must not leave an
  // OpenMP region, so the first one is kept and rethrown after it.
  std::exception_ptr error;
  std::mutex error_mutex;
  const double max_depth = 65534.0 / depth_factor;
#pragma omp parallel for schedule(dynamic, 1)
  for (int i = 0; i < opt.frames; ++i) {
    try {
      {
        std::lock_guard<std::mutex> lock(error_mutex);
        if (error) continue;
      }
      ImageRGB8 rgb;
      ImageF depth, cosi;
      const Eigen::Isometry3d& T_world_depth = res.T_world_cam[static_cast<size_t>(i)];
      std::vector<Eigen::Isometry3d> rows;
      if (opt.rolling_shutter_readout > 0) {
        rows.resize(static_cast<size_t>(K_colour.height));
        for (int y = 0; y < K_colour.height; ++y) {
          const double frac = (static_cast<double>(y) / std::max(1, K_colour.height - 1) - 0.5) *
                              opt.rolling_shutter_readout * opt.motion.fps;  // in frames, |frac| <= 1/2
          rows[static_cast<size_t>(y)] = poseAlongPath(res.T_world_cam, i, frac) * T_depth_colour;
        }
      }
      renderView(room, K_colour, T_world_depth * T_depth_colour, opt.supersample, &rgb, &depth, &cosi,
                 rows.empty() ? nullptr : &rows);
      if (opt.unregistered_depth) {  // the depth map from the depth camera itself
        ImageRGB8 unused;
        renderView(room, K, T_world_depth, 1, &unused, &depth, &cosi);
      }
      applyDepthNoise(opt.noise, cosi, opt.seed, i, &depth);
      for (float& d : depth.vector())
        if (static_cast<double>(d) > max_depth) d = 0.0f;  // beyond the format's 16-bit range: no measurement
      if (opt.format == DatasetFormat::kTum) writePNG(rgbPath(i), rgb);
      else writeJPEG(rgbPath(i), rgb, opt.jpeg_quality);
      writeDepthPNG16(depthPath(i), depth, depth_factor);
      if (opt.format == DatasetFormat::kSevenScenes)
        writeText(joinPath(out, "frame-" + index6(i) + ".pose.txt"),
                  matrixRowMajor(res.T_world_cam[static_cast<size_t>(i)], "\n") + "\n");
    } catch (...) {
      std::lock_guard<std::mutex> lock(error_mutex);
      if (!error) error = std::current_exception();
    }
  }
  if (error) std::rethrow_exception(error);

  // Index files.
  writeCameraYaml(joinPath(out, "camera.yaml"), K, depth_factor);
  if (opt.format == DatasetFormat::kTum) {
    std::string rgb_txt = "# color images\n# file: 'geogs synthetic seed " + std::to_string(opt.seed) +
                          "'\n# timestamp filename\n";
    std::string depth_txt = "# depth maps\n# file: 'geogs synthetic seed " + std::to_string(opt.seed) +
                            "'\n# timestamp filename\n";
    std::string assoc;
    Trajectory gt;
    for (int i = 0; i < opt.frames; ++i) {
      const std::string ts = stampName(res.timestamps[static_cast<size_t>(i)]);
      rgb_txt += ts + " rgb/" + ts + ".png\n";
      depth_txt += ts + " depth/" + ts + ".png\n";
      assoc += ts + " rgb/" + ts + ".png " + ts + " depth/" + ts + ".png\n";
      // Ground truth at the timestamp exactly as written in the file names.
      gt.push_back({std::stod(ts), res.T_world_cam[static_cast<size_t>(i)]});
    }
    writeText(joinPath(out, "rgb.txt"), rgb_txt);
    writeText(joinPath(out, "depth.txt"), depth_txt);
    writeText(joinPath(out, "associations.txt"), assoc);
    writeTumTrajectory(joinPath(out, "groundtruth.txt"), gt);
  } else if (opt.format == DatasetFormat::kReplica) {
    std::string traj;
    for (const auto& T : res.T_world_cam) traj += matrixRowMajor(T, " ") + "\n";
    writeText(joinPath(out, "traj.txt"), traj);
  } else {
    char buf[256];
    std::snprintf(buf, sizeof(buf), "%.9e 0 %.9e\n0 %.9e %.9e\n0 0 1\n", K.fx, K.cx, K.fy, K.cy);
    writeText(joinPath(out, "camera-intrinsics.txt"), buf);
  }
  {
    char buf[1024];
    std::snprintf(buf, sizeof(buf),
                  "format %s\nframes %d\nwidth %d\nheight %d\nfocal %.9g\nseed %u\nmotion %s\ntrajectory_file %s\n"
                  "fps %.9g\nroom %.9g %.9g %.9g\ndepth_noise_sigma %.9g\nholes %d\nsupersample %d\n"
                  "removed_objects %d\nunregistered_depth %d\ncolour_focal %.9g\ndepth_offset %.9g %.9g %.9g\n"
                  "rolling_shutter_readout %.9g\n",
                  toString(opt.format).c_str(), opt.frames, opt.width, opt.height, K.fx, opt.seed,
                  opt.motion.kind == MotionKind::kHandheld ? "handheld" : opt.motion.kind == MotionKind::kLoop ? "loop" : "file",
                  opt.motion.trajectory_file.empty() ? "-" : opt.motion.trajectory_file.c_str(), opt.motion.fps,
                  opt.room.size.x(), opt.room.size.y(), opt.room.size.z(), opt.noise.sigma, opt.noise.holes ? 1 : 0,
                  opt.supersample, res.removed_objects, opt.unregistered_depth ? 1 : 0, K_colour.fx,
                  opt.depth_offset.x(), opt.depth_offset.y(), opt.depth_offset.z(), opt.rolling_shutter_readout);
    writeText(joinPath(out, "synthetic.txt"), buf);
  }
  res.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  return res;
}

}  // namespace geogs
