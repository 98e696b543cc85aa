#include "datasets/synthetic_motion.h"

#include <algorithm>
#include <cmath>
#include <random>

#include "core/error.h"
#include "core/trajectory_eval.h"
#include "core/trajectory_io.h"

namespace geogs {

MotionKind parseMotionKind(const std::string& name) {
  if (name == "handheld") return MotionKind::kHandheld;
  if (name == "loop") return MotionKind::kLoop;
  if (name == "file") return MotionKind::kFile;
  throwInputError("motion", "kind", name, "must be one of handheld, loop, file");
}

void MotionOptions::Check() const {
  GEOGS_CHECK_OPTION("MotionOptions", *this, fps, std::isfinite(fps) && fps > 0 && fps <= 1000, "in (0, 1000]");
  GEOGS_CHECK_OPTION("MotionOptions", *this, camera_height, std::isfinite(camera_height) && camera_height > 0.3,
                     "finite and > 0.3 m");
  GEOGS_CHECK_OPTION("MotionOptions", *this, wander, std::isfinite(wander) && wander >= 0, "finite and >= 0");
  GEOGS_CHECK_OPTION("MotionOptions", *this, yaw_sweep, std::isfinite(yaw_sweep) && yaw_sweep >= 0 && yaw_sweep <= M_PI,
                     "in [0, pi]");
  if (kind == MotionKind::kFile && trajectory_file.empty())
    throwInputError("MotionOptions", "trajectory_file", "''", "must name a TUM file when kind is file");
}

Eigen::Isometry3d lookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target, double roll) {
  const Eigen::Vector3d z = (target - eye).normalized();
  Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitZ());
  if (x.norm() < 1e-9) x = Eigen::Vector3d::UnitX();  // looking straight up/down
  x.normalize();
  const Eigen::Vector3d y = z.cross(x);  // image down
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear().col(0) = x;
  T.linear().col(1) = y;
  T.linear().col(2) = z;
  T.linear() = T.linear() * Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T.translation() = eye;
  return T;
}

namespace {

Eigen::Vector3d viewDirection(double yaw, double pitch) {
  return {std::cos(pitch) * std::cos(yaw), std::cos(pitch) * std::sin(yaw), std::sin(pitch)};
}

constexpr double kTwoPi = 2.0 * M_PI;
// Clearance between the camera path and the walls: furniture occupies the 1 m along the walls and
// the camera must see it from >= 0.5 m (Kinect's minimum range is about 0.5 m).
constexpr double kWallClearance = 1.5;

}  // namespace

std::vector<Eigen::Isometry3d> generateMotion(const MotionOptions& o, int frames, const Eigen::Vector3d& S,
                                              uint32_t seed) {
  o.Check();
  if (frames < 1) throwInputError("generateMotion", "frames", frames, "must be >= 1");
  const Eigen::Vector3d c = 0.5 * S;
  const double h = std::clamp(o.camera_height, 0.5, S.z() - 0.5);
  std::mt19937 rng(seed ^ 0x5EED1234u);
  // std::mt19937's output is fixed by the standard, std::uniform_real_distribution's mapping is not:
  // map the 32-bit words by hand so that sequences are identical with every standard library.
  auto phase = [](std::mt19937& g) { return kTwoPi * (static_cast<double>(g()) + 0.5) / 4294967296.0; };
  double ph[16];
  for (double& p : ph) p = phase(rng);
  std::vector<Eigen::Isometry3d> poses;
  poses.reserve(static_cast<size_t>(frames));

  if (o.kind == MotionKind::kHandheld) {
    const double ax = std::min(o.wander, std::max(0.0, S.x() / 2 - kWallClearance));
    const double ay = std::min(o.wander, std::max(0.0, S.y() / 2 - kWallClearance));
    const double yaw0 = phase(rng);
    for (int i = 0; i < frames; ++i) {
      const double t = i / o.fps;
      auto s = [&](double f, int k) { return std::sin(kTwoPi * f * t + ph[k]); };
      // Slow wander (periods 13-40 s) plus a millimetre tremor at 1-2 Hz, as a hand-held camera.
      Eigen::Vector3d eye = c;
      eye.x() += ax * (0.7 * s(0.031, 0) + 0.3 * s(0.077, 1));
      eye.y() += ay * (0.7 * s(0.027, 2) + 0.3 * s(0.069, 3));
      eye.z() = h + 0.12 * s(0.05, 4);
      eye += 0.003 * Eigen::Vector3d(s(1.3, 5), s(1.7, 6), s(2.1, 7));
      // Heading: a slow turn around the room (0.063 rad/s) with a sinusoidal sweep on top.
      const double yaw = yaw0 + 0.063 * t + o.yaw_sweep * (0.75 * s(0.021, 8) + 0.25 * s(0.053, 9));
      const double pitch = -0.3 + 0.15 * s(0.037, 10);  // looking ~17 deg down at furniture
      const double roll = 0.05 * s(0.045, 11) + 0.003 * s(1.9, 12);
      poses.push_back(lookAt(eye, eye + viewDirection(yaw, pitch), roll));
    }
  } else if (o.kind == MotionKind::kLoop) {
    // An ellipse around the room centre, looking outwards at the walls. All terms are integer
    // harmonics of the loop angle theta = 2 pi i / (N - 1), so frame N-1 repeats frame 0 exactly.
    const double rx = std::max(0.2, S.x() / 2 - kWallClearance - 0.1);
    const double ry = std::max(0.2, S.y() / 2 - kWallClearance - 0.1);
    const double yaw_phase = phase(rng);
    for (int i = 0; i < frames; ++i) {
      const double th = frames > 1 ? kTwoPi * i / (frames - 1) : 0.0;
      const Eigen::Vector3d eye(c.x() + rx * std::cos(th + yaw_phase), c.y() + ry * std::sin(th + yaw_phase),
                                h + 0.08 * std::sin(2 * th));
      const double yaw = th + yaw_phase + 0.35 * std::sin(3 * th);
      const double pitch = -0.25 + 0.1 * std::sin(2 * th);
      poses.push_back(lookAt(eye, eye + viewDirection(yaw, pitch), 0.04 * std::sin(4 * th)));
    }
  } else {
    const Trajectory traj = readTumTrajectory(o.trajectory_file);
    const double t0 = traj.front().timestamp;
    const double duration = traj.back().timestamp - t0;
    const double needed = (frames - 1) / o.fps;
    if (needed > duration)
      throwInputError(o.trajectory_file, "duration", duration,
                      "is shorter than the " + std::to_string(needed) + " s needed for " + std::to_string(frames) +
                          " frames at " + std::to_string(o.fps) + " fps (use fewer --frames)");
    // Mocap dropouts: interpolate across gaps of at most 0.1 s (10 samples at 100 Hz).
    constexpr double kMaxGap = 0.1;
    for (int i = 0; i < frames; ++i) {
      const double t = t0 + i / o.fps;
      Eigen::Isometry3d T;
      if (!interpolatePose(traj, std::min(t, traj.back().timestamp), kMaxGap, &T))
        throwInputError(o.trajectory_file, "timestamp", t, "lies in a gap of more than 0.1 s between poses");
      poses.push_back(T);
    }
    Eigen::Vector3d lo = poses.front().translation(), hi = lo;
    for (const auto& T : poses) {
      lo = lo.cwiseMin(T.translation());
      hi = hi.cwiseMax(T.translation());
    }
    // Horizontal: centre the bounding box. Vertical: keep TUM's heights (mocap floor at z = 0)
    // if they fit 0.3 m below the ceiling and above the floor, else centre them.
    Eigen::Vector3d shift = c - 0.5 * (lo + hi);
    constexpr double kClear = 0.3;
    if (lo.z() >= kClear && hi.z() <= S.z() - kClear) shift.z() = 0.0;
    for (int k = 0; k < 3; ++k)
      if (hi[k] - lo[k] > S[k] - 2 * kClear)
        throwInputError(o.trajectory_file, "extent along " + std::string(1, "xyz"[k]), hi[k] - lo[k],
                        "must be <= room size " + std::to_string(S[k]) + " m - 0.6 m (enlarge the room)");
    for (auto& T : poses) T.translation() += shift;
  }
  return poses;
}

}  // namespace geogs
