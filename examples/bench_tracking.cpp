// Tracking-only run over an RGB-D dataset (`bench_tracking --help` lists the options):
//   bench_tracking <camera.yaml> <format: tum|replica|sevenscenes> <sequence_dir> <output_dir> [options]
// --blank-frames A:B: frames A..B-1 are replaced by a uniform grey image without depth (a covered lens): tracking
//   is lost there and must come back by relocalisation against the map when the real frames resume at B. The JSON
//   then gives `reloc_frame` (the first frame tracked again, -1 if none) and the ATE of the frames from there on.
// Prints per-frame progress, writes CameraTrajectory_TUM.txt, KeyFrameTrajectory_TUM.txt and
// TrackingTime.txt to output_dir, evaluates ATE against the sequence's ground truth, and prints a
// table and a final JSON line.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <optional>
#include <string>
#include <vector>

#include "core/command_line.h"
#include "core/error.h"
#include "core/json.h"
#include "core/ordered_prefetcher.h"
#include "core/trajectory_eval.h"
#include "datasets/sequence.h"
#include "orb_slam3/tracker.h"

namespace {
double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const double idx = p * static_cast<double>(v.size() - 1);
  const size_t lo = static_cast<size_t>(idx), hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (v[hi] - v[lo]) * (idx - static_cast<double>(lo));
}
}  // namespace

int main(int argc, char** argv) {
  geogs::orb::TrackerOptions opt;
  std::string camera_file, format, sequence_dir, out_dir, blank;
  size_t max_frames = SIZE_MAX;
  bool quiet = false, no_loop = false, no_thread = false;
  int pipeline = 0;  // frames in flight ahead of the tracker (0: none)
  double dense_weight = -1;  // < 0: the camera file's Tracking.DenseDepthWeight (or off)
  double depth_sigma = -1;  // < 0: the camera file's RGBD.DepthNoiseCoeff (or the ORB-SLAM residual)
  double rolling_shutter = -1;  // < 0: the camera file's Camera1.RollingShutterReadout (or global shutter)
  CLI::App app{"Tracking-only run over an RGB-D dataset: trajectories, ATE against the ground truth, per-frame "
               "times and stages; a table and a final JSON line"};
  app.add_option("CAMERA", camera_file, "ORB-SLAM3 camera file")->required();
  app.add_option("FORMAT", format, "tum, replica or sevenscenes")->required();
  app.add_option("SEQUENCE", sequence_dir, "the sequence's directory")->required();
  app.add_option("OUTPUT", out_dir, "output directory (trajectories, TrackingTime.txt)")->required();
  app.add_flag("--deterministic", opt.deterministic, "local mapping and loop closing inline, in order");
  app.add_flag("--no-loop", no_loop, "no loop closing");
  app.add_flag("--no-thread", no_thread, "local mapping in the tracking thread");
  app.add_flag("--quiet", quiet, "no per-frame progress");
  app.add_option("--pipeline", pipeline,
                 "frame pipeline with N frames in flight: workers read the next frames and extract their ORB features "
                 "while this one is tracked (the drivers do with framePipelineDepth(); 0: off)")
      ->check(CLI::Range(0, 16));
  app.add_flag("--pose-solver-ceres", opt.optimizer.pose_solver_ceres, "the reference (Ceres) pose solver");
  app.add_option("--max-frames", max_frames, "at most N frames");
  app.add_option("--depth-sigma", depth_sigma, "depth noise sigma_z = K z^2 of the RGB-D residual (0: ORB-SLAM's u_r)")
      ->check(geogs::kFinite);
  app.add_option("--dense-weight", dense_weight, "Tracking.DenseDepthWeight (overrides the camera file)")
      ->check(geogs::kFinite);
  app.add_option("--rolling-shutter", rolling_shutter, "Camera1.RollingShutterReadout in seconds (0: global shutter)")
      ->check(geogs::kFinite);
  app.add_option("--dense-stride", opt.dense.stride, "pixel stride of the dense depth term");
  app.add_option("--keyframe-min-overlap", opt.keyframe_min_overlap,
                 "TrackerOptions::keyframe_min_overlap (0: ORB-SLAM3's keyframe rule only)")
      ->check(geogs::kFinite);
  app.add_option("--blank-frames", blank,
                 "A:B: frames A..B-1 replaced by a uniform grey image without depth (a covered lens); the JSON gives "
                 "reloc_frame and the ATE from there on");
  if (const auto rc = geogs::parseCommandLine(app, argc, argv)) return *rc;
  try {
    if (no_loop) opt.loop_closing = false;
    if (no_thread) opt.local_mapping_thread = false;
    size_t blank_from = 0, blank_to = 0;  // [from, to): covered-lens frames (none when equal)
    if (!blank.empty()) {
      char tail = 0;
      if (std::sscanf(blank.c_str(), "%zu:%zu%c", &blank_from, &blank_to, &tail) != 2 || blank_from >= blank_to)
        geogs::throwInputError("command line", "--blank-frames", blank, "must be A:B with frame indices A < B");
    }
    geogs::CameraFileOptions settings = geogs::loadCameraFile(camera_file);
    if (depth_sigma >= 0) {
      settings.depth_noise_coeff = depth_sigma;
      opt.optimizer.depth_sigma_coeff = depth_sigma;
    }
    if (dense_weight >= 0) {
      settings.dense_depth_weight = dense_weight;
      opt.dense.weight = dense_weight;
    }
    if (rolling_shutter >= 0) settings.rolling_shutter_readout = rolling_shutter;
    geogs::SequenceOptions so;
    so.camera_file = std::filesystem::absolute(camera_file).string();
    auto seq = geogs::openSequence(format, sequence_dir, so);
    std::filesystem::create_directories(out_dir);
    // The sequence's image size wins (the yaml may be shared between resolutions).
    settings.camera.width = seq->intrinsics().width;
    settings.camera.height = seq->intrinsics().height;
    geogs::orb::Tracker tracker(settings, opt, nullptr);
    const size_t n = std::min(max_frames, seq->size());
    size_t lost = 0, not_initialised = 0, keyframes = 0;
    double load_s = 0, extract_s = 0, wait_s = 0, track_map_s = 0, keyframe_s = 0;
    std::vector<double> cpu_times;
    long reloc_frame = blank_to > blank_from ? -1 : 0;  // first frame tracked again after the covered lens
    double reloc_timestamp = 0;
    const auto t_start = std::chrono::steady_clock::now();
    // One frame read (and, with --pipeline, its features extracted): on this thread, or ahead on a worker.
    struct Loaded {
      geogs::Frame frame;
      geogs::orb::ExtractedFeatures features;
      double load_seconds = 0;
    };
    auto load = [&](int64_t i) {
      const auto tl = std::chrono::steady_clock::now();
      Loaded l;
      l.frame = seq->frame(static_cast<size_t>(i));
      if (static_cast<size_t>(i) >= blank_from && static_cast<size_t>(i) < blank_to) {
        l.frame.rgb = geogs::ImageRGB8(l.frame.rgb.width(), l.frame.rgb.height(), 3, 128);
        l.frame.depth = geogs::ImageF(l.frame.depth.width(), l.frame.depth.height(), 1, 0.0f);
      }
      l.load_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - tl).count();
      if (pipeline > 0) l.features = tracker.extractFeatures(l.frame.rgb);
      return l;
    };
    std::optional<geogs::OrderedPrefetcher<Loaded>> ahead;
    if (pipeline > 0) ahead.emplace(load, 0, static_cast<int64_t>(n), pipeline);
    double extract_ahead_s = 0;
    std::vector<double> intervals;  // between consecutive frames' ends of track(): the pipeline's period
    auto last_end = std::chrono::steady_clock::now();
    for (size_t i = 0; i < n; ++i) {
      Loaded l = ahead ? ahead->next() : load(i);
      load_s += l.load_seconds;
      extract_ahead_s += l.features.seconds;
      const geogs::Frame& f = l.frame;
      auto r = pipeline > 0 ? tracker.track(f.rgb, f.depth, f.timestamp, std::move(l.features))
                        : tracker.track(f.rgb, f.depth, f.timestamp);
      const auto end = std::chrono::steady_clock::now();
      if (i > 0) intervals.push_back(std::chrono::duration<double>(end - last_end).count());
      last_end = end;
      // Not initialised: before the map exists (or after an early reset); a rolling-shutter camera's first frame
      // waits for the second and then enters the trajectory as the first keyframe.
      if (r.state == geogs::orb::TrackingState::NotInitialized) ++not_initialised;
      else lost += r.state != geogs::orb::TrackingState::Ok;
      extract_s += r.extract_seconds;
      cpu_times.push_back(r.cpu_seconds);
      wait_s += r.wait_seconds;
      track_map_s += r.track_map_seconds;
      keyframe_s += r.keyframe_seconds;
      keyframes += r.new_keyframe;
      if (reloc_frame < 0 && i >= blank_to && r.state == geogs::orb::TrackingState::Ok) {
        reloc_frame = static_cast<long>(i);
        reloc_timestamp = f.timestamp;
      }
      if (!quiet && (i % 20 == 0 || i + 1 == n || r.state != geogs::orb::TrackingState::Ok))
        std::printf("frame %5zu/%zu  t=%.3f  %-14s  %6.1f ms  kfs=%zu  points=%zu\n", i + 1, n, f.timestamp,
                    geogs::orb::toString(r.state), r.seconds * 1e3, tracker.numKeyframes(), tracker.numMapPoints());
    }
    tracker.shutdown();
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
    tracker.saveCameraTrajectoryTUM(out_dir + "/CameraTrajectory_TUM.txt");
    tracker.saveKeyFrameTrajectoryTUM(out_dir + "/KeyFrameTrajectory_TUM.txt");
    tracker.saveTrackingTimes(out_dir + "/TrackingTime.txt");

    std::vector<double> times;
    const double per_frame_ms = 1e3 / static_cast<double>(n);
    std::printf("mean per frame: frame build (ORB extraction, undistortion, depth) %.1f ms, wait for map lock %.1f ms, "
                "tracking against the map %.1f ms, keyframe decision %.1f ms\n",
                extract_s * per_frame_ms, wait_s * per_frame_ms, track_map_s * per_frame_ms, keyframe_s * per_frame_ms);
    {
      FILE* fp = std::fopen((out_dir + "/TrackingTime.txt").c_str(), "r");
      double t;
      while (fp && std::fscanf(fp, "%lf", &t) == 1) times.push_back(t);
      if (fp) std::fclose(fp);
    }
    geogs::Trajectory est;
    for (auto& [t, T] : tracker.cameraTrajectory()) est.push_back({t, T});
    double ate = -1, ate_max = -1;
    double ate_after = -1;  // after a covered lens: the frames from the relocalisation on, same alignment
    size_t matched = 0;
    if (seq->hasGroundTruth() && est.size() >= 3) {
      auto ev = geogs::evaluateTrajectory(seq->groundTruth(), est);
      ate = ev.ate.rmse;
      ate_max = ev.ate.max;
      matched = ev.matches.size();
      double sq = 0;
      size_t cnt = 0;
      for (size_t k = 0; reloc_frame > 0 && k < ev.matches.size(); ++k)
        if (est[ev.matches[k].second].timestamp >= reloc_timestamp - 1e-6) {
          sq += ev.ate_errors[k] * ev.ate_errors[k];
          ++cnt;
        }
      if (cnt) ate_after = std::sqrt(sq / static_cast<double>(cnt));
    }
    // Keyframe trajectory (ORB-SLAM papers report this one on TUM): its own rigid alignment.
    geogs::Trajectory kf_est;
    for (auto& [t, T] : tracker.keyFrameTrajectory()) kf_est.push_back({t, T});
    double kf_ate = -1;
    if (seq->hasGroundTruth() && kf_est.size() >= 3) kf_ate = geogs::evaluateTrajectory(seq->groundTruth(), kf_est).ate.rmse;
    const auto st = tracker.stats();
    std::printf("local mapping: %.1f ms per keyframe, local BA %.1f ms per run (%zu runs)\n",
                1e3 * st.local_mapping_seconds / std::max<double>(1.0, static_cast<double>(keyframes)),
                1e3 * st.local_ba_seconds / std::max<double>(1.0, static_cast<double>(st.local_ba_runs)), st.local_ba_runs);
    const double med = percentile(times, 0.5) * 1e3, p95 = percentile(times, 0.95) * 1e3;
    const double cpu_med = percentile(cpu_times, 0.5) * 1e3, cpu_p95 = percentile(cpu_times, 0.95) * 1e3;
    std::printf("tracking thread CPU time per frame: median %.1f ms, p95 %.1f ms\n", cpu_med, cpu_p95);
    const double interval_med = percentile(intervals, 0.5) * 1e3;
    std::printf("frame interval (reading%s and tracking): median %.1f ms = %.1f frames per second%s\n",
                pipeline > 0 ? ", extraction ahead" : "", interval_med, interval_med > 0 ? 1e3 / interval_med : 0.0,
                pipeline > 0 ? " (pipelined)" : "");
    std::printf("\n| sequence | frames | tracked | lost | keyframes | map points | loops | ATE RMSE (cm) | "
                "ATE max (cm) | keyframe ATE RMSE (cm) | median ms | p95 ms |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    std::printf("| %s | %zu | %zu | %zu | %zu | %zu | %zu | %.2f | %.2f | %.2f | %.1f | %.1f |\n", seq->name().c_str(), n,
                est.size(), lost, tracker.numKeyframes(), tracker.numMapPoints(), st.loops_closed, ate * 100,
                ate_max * 100, kf_ate * 100, med, p95);
    using geogs::jsonRounded;
    const geogs::Json line = {
        {"bench", "tracking"},
        {"sequence", seq->name()},
        {"frames", n},
        {"tracked", est.size()},
        {"lost", lost},
        {"not_initialised", not_initialised},
        {"ate_matched", matched},
        {"keyframes", tracker.numKeyframes()},
        {"keyframes_created", keyframes},
        {"map_points", tracker.numMapPoints()},
        {"loops", st.loops_closed},
        {"relocalisations", st.relocalisations},
        {"resets", st.map_resets},
        {"loop_candidates", st.loop_candidates},
        {"loop_consistent", st.loop_consistent},
        {"loop_rejected", st.loop_rejected_geometry},
        {"ate_rmse_m", jsonRounded(ate, 6)},
        {"ate_max_m", jsonRounded(ate_max, 6)},
        {"kf_ate_rmse_m", jsonRounded(kf_ate, 6)},
        {"median_ms", jsonRounded(med, 2)},
        {"p95_ms", jsonRounded(p95, 2)},
        {"cpu_median_ms", jsonRounded(cpu_med, 2)},
        {"cpu_p95_ms", jsonRounded(cpu_p95, 2)},
        {"frame_build_ms", jsonRounded(extract_s * per_frame_ms, 3)},
        {"map_wait_ms", jsonRounded(wait_s * per_frame_ms, 3)},
        {"track_map_ms", jsonRounded(track_map_s * per_frame_ms, 3)},
        {"keyframe_ms", jsonRounded(keyframe_s * per_frame_ms, 3)},
        {"blank_from", blank_from},
        {"blank_to", blank_to},
        {"reloc_frame", reloc_frame},
        {"ate_after_reloc_m", jsonRounded(ate_after, 6)},
        {"rolling_shutter_s", jsonRounded(settings.rolling_shutter_readout, 4)},
        {"track_inliers", st.track_inliers},
        {"track_chi2_mean",
         jsonRounded(st.track_inliers ? st.track_chi2_sum / static_cast<double>(st.track_inliers) : 0.0, 4)},
        {"wall_s", jsonRounded(wall, 2)},
        {"load_s", jsonRounded(load_s, 2)},
        {"pipeline", pipeline},
        {"extract_ahead_ms", jsonRounded(extract_ahead_s * per_frame_ms, 3)},
        {"interval_median_ms", jsonRounded(interval_med, 2)},
        {"deterministic", opt.deterministic},
        {"loop_closing", opt.loop_closing}};
    std::printf("%s\n", geogs::jsonLine(line).c_str());
    return 0;
  } catch (const geogs::InputError& e) {
    std::fprintf(stderr, "bench_tracking: %s\n", e.what());
    return 2;  // bad input, as every program of the project
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_tracking: %s\n", e.what());
    return 1;
  }
}
