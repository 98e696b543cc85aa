// evaluate_trajectory GT EST [--max-dt 0.02] [--offset 0] [--sim3] [--rpe-delta 1.0 | --rpe-frames N]
//                    [--aligned OUT.txt] [--load-frames]
// ATE (as the TUM benchmark's evaluate_ate.py) and RPE of a TUM-format estimate against ground truth.
// GT is a TUM file, or FORMAT:DIR (tum:, replica:, sevenscenes:) to take the ground truth of a
// dataset through its loader (per-frame poses at the frames' timestamps); --load-frames then also
// decodes every frame and reports image/depth statistics. Prints a table, then, as the last line,
// one JSON object.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>

#include "core/command_line.h"
#include "core/error.h"
#include "core/json.h"
#include "core/trajectory_eval.h"
#include "core/trajectory_io.h"
#include "datasets/sequence.h"

int main(int argc, char** argv) {
  std::string gt_path, est_path, aligned_path;
  bool load_frames = false;
  geogs::TrajectoryEvalOptions opt;
  std::string rpe_frames;
  CLI::App app{"ATE (as the TUM benchmark's evaluate_ate.py) and RPE of a TUM-format estimate against ground truth"};
  app.add_option("GT", gt_path,
                 "ground truth: a TUM trajectory 'timestamp tx ty tz qx qy qz qw' (world-from-camera), or FORMAT:DIR "
                 "(tum:, replica:, sevenscenes:) for a dataset's ground truth")
      ->required();
  app.add_option("EST", est_path, "the estimate, a TUM trajectory")->required();
  app.add_option("--max-dt", opt.max_dt, "association threshold in seconds (evaluate_ate.py's default)")
      ->capture_default_str()
      ->check(geogs::kFinite);
  app.add_option("--offset", opt.offset, "time offset added to EST timestamps (s)")->capture_default_str()->check(geogs::kFinite);
  app.add_flag("--sim3", opt.sim3, "align with scale (monocular); default rigid");
  auto* delta = app.add_option("--rpe-delta", opt.rpe_delta, "RPE interval in seconds")->capture_default_str()->check(geogs::kFinite);
  auto* frames = app.add_option("--rpe-frames", rpe_frames,
                                "RPE interval in frames (N); without N, --rpe-delta counts frames")
                     ->expected(0, 1)
                     ->check(CLI::PositiveNumber);
  app.add_option("--aligned", aligned_path, "write the aligned EST trajectory (TUM format)");
  app.add_flag("--load-frames", load_frames, "with GT as FORMAT:DIR: decode every frame and print depth statistics");
  if (const auto rc = geogs::parseCommandLine(app, argc, argv)) return *rc;
  try {
    if (frames->count() > 0) {
      opt.rpe_delta_in_frames = true;
      if (!rpe_frames.empty()) {
        const double n = std::stod(rpe_frames);
        if (n != std::floor(n)) geogs::throwInputError("command line", "--rpe-frames", rpe_frames, "must be a whole number >= 1");
        if (delta->count() > 0) geogs::throwInputError("command line", "--rpe-frames N and --rpe-delta D: give one interval");
        opt.rpe_delta = n;
      }
    }
    geogs::Trajectory gt;
    geogs::Json dataset_json = geogs::Json::object();  // members appended to the result line
    const size_t colon = gt_path.find(':');
    if (colon != std::string::npos && colon > 1) {  // FORMAT:DIR (a 1-letter prefix would be a drive)
      const auto seq = geogs::openSequence(gt_path.substr(0, colon), gt_path.substr(colon + 1));
      gt = seq->groundTruth();
      if (gt.empty()) geogs::throwInputError(gt_path, "the dataset has no ground-truth poses");
      const geogs::PinholeIntrinsics& K = seq->intrinsics();
      std::printf("dataset %s: %zu frames, %dx%d, fx %.3f fy %.3f cx %.3f cy %.3f, depth factor %g\n",
                  gt_path.c_str(), seq->size(), K.width, K.height, K.fx, K.fy, K.cx, K.cy, seq->depthFactor());
      dataset_json["dataset_frames"] = seq->size();
      if (load_frames) {
        const auto t0 = std::chrono::steady_clock::now();
        double valid = 0, depth_sum = 0, pixels = 0;
        for (size_t i = 0; i < seq->size(); ++i) {
          const geogs::Frame f = seq->frame(i);
          for (float d : f.depth.vector()) {
            pixels += 1;
            if (d > 0) {
              valid += 1;
              depth_sum += static_cast<double>(d);
            }
          }
        }
        const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        std::printf("loaded %zu frames in %.2f s (%.1f frames/s): valid depth %.2f %%, mean depth %.3f m\n", seq->size(),
                    secs, seq->size() / secs, 100.0 * valid / pixels, valid > 0 ? depth_sum / valid : 0.0);
        dataset_json["valid_depth_fraction"] = valid / pixels;
        dataset_json["mean_depth_m"] = valid > 0 ? depth_sum / valid : 0.0;
        dataset_json["load_seconds"] = secs;
      }
    } else {
      gt = geogs::readTumTrajectory(gt_path);
    }
    const geogs::Trajectory est = geogs::readTumTrajectory(est_path);
    const geogs::TrajectoryEvalResult r = geogs::evaluateTrajectory(gt, est, opt);

    if (!aligned_path.empty()) {
      geogs::Trajectory aligned = est;
      for (auto& p : aligned) {
        Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
        T.linear() = r.alignment.R * p.T_world_cam.linear();
        T.translation() = r.alignment.apply(p.T_world_cam.translation());
        p.T_world_cam = T;
      }
      geogs::writeTumTrajectory(aligned_path, aligned);
    }

    std::printf("GT  %s (%zu poses)\nEST %s (%zu poses)\n", gt_path.c_str(), gt.size(), est_path.c_str(), est.size());
    std::printf("alignment: %s, scale %.6f, max_dt %.4f s\n", opt.sim3 ? "Sim(3)" : "SE(3)", r.alignment.scale,
                opt.max_dt);
    std::printf("%-22s %10s %10s %10s %10s %10s %10s %8s\n", "metric", "rmse", "mean", "median", "std", "min", "max",
                "count");
    auto row = [](const char* name, const geogs::ErrorStats& s) {
      std::printf("%-22s %10.6f %10.6f %10.6f %10.6f %10.6f %10.6f %8zu\n", name, s.rmse, s.mean, s.median, s.stddev,
                  s.min, s.max, s.count);
    };
    row("ATE trans [m]", r.ate);
    const std::string unit = opt.rpe_delta_in_frames ? "frames" : "s";
    char name_t[64], name_r[64];
    std::snprintf(name_t, sizeof(name_t), "RPE trans [m/%g%s]", opt.rpe_delta, unit.c_str());
    std::snprintf(name_r, sizeof(name_r), "RPE rot [deg/%g%s]", opt.rpe_delta, unit.c_str());
    // No pair of poses the RPE interval apart: there is no RPE (null), not an RPE of 0.
    const bool has_rpe = r.rpe_trans.count > 0;
    if (has_rpe) {
      row(name_t, r.rpe_trans);
      row(name_r, r.rpe_rot_deg);
    } else {
      std::printf("%-22s %10s   (no pose pair %g %s apart)\n", name_t, "n/a", opt.rpe_delta, unit.c_str());
    }
    geogs::Json out;
    out["pairs"] = r.matches.size();
    out["ate_rmse_m"] = r.ate.rmse;
    out["ate_mean_m"] = r.ate.mean;
    out["ate_median_m"] = r.ate.median;
    out["ate_std_m"] = r.ate.stddev;
    out["ate_max_m"] = r.ate.max;
    out["scale"] = r.alignment.scale;
    out["sim3"] = opt.sim3;
    out["rpe_pairs"] = r.rpe_trans.count;
    out["rpe_trans_rmse_m"] = has_rpe ? geogs::Json(r.rpe_trans.rmse) : geogs::Json(nullptr);
    out["rpe_rot_rmse_deg"] = has_rpe ? geogs::Json(r.rpe_rot_deg.rmse) : geogs::Json(nullptr);
    out["rpe_delta"] = opt.rpe_delta;
    out["rpe_delta_unit"] = unit;
    out["gt_length_m"] = r.gt_length_m;
    out.update(dataset_json);
    std::printf("%s\n", geogs::jsonLine(out).c_str());
    return 0;
  } catch (const geogs::InputError& e) {
    std::fprintf(stderr, "evaluate_trajectory: %s\n", e.what());
    return 2;  // bad input, as every other program of the project
  } catch (const std::exception& e) {
    std::fprintf(stderr, "evaluate_trajectory: error: %s\n", e.what());
    return 1;
  }
}
