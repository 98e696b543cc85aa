#include "system/rgbd_driver.h"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <iostream>

#include "core/camera_file.h"
#include "core/error.h"
#include "core/ordered_prefetcher.h"
#include "core/trajectory_eval.h"
#include "gaussian_mapper/mapper_options.h"
#include "orb_slam3/tracker.h"
#include "system/live_source.h"
#include "system/live_view.h"
#include "system/output_dir.h"
#include "system/pacing.h"
#include "system/slam_system.h"
#include "system/stop_signal.h"

namespace geogs::system {

namespace {

/// --poses: the pose of each of `seq`'s frames from args.poses_file (nullopt where it has none within
/// kPosesFileMaxDt). Throws InputError naming the file when none of the frames the run reads gets one; says how
/// many are skipped otherwise.
std::vector<std::optional<Eigen::Isometry3d>> posesFromFile(const RunArgs& args, const Sequence& seq) {
  TrajectoryReadOptions read_options;
  read_options.require_sorted = false;  // exports (COLMAP's images.txt turned into TUM lines) need not be in time order
  const Trajectory file_poses = readTumTrajectory(args.poses_file, read_options);
  const std::vector<double> stamps = seq.timestamps();
  std::vector<std::optional<Eigen::Isometry3d>> poses = posesAtTimestamps(file_poses, stamps, kPosesFileMaxDt);
  const size_t used = args.max_frames > 0 ? std::min<size_t>(static_cast<size_t>(args.max_frames), stamps.size())
                                          : stamps.size();  // the frames this run reads
  const auto missing = std::count_if(poses.begin(), poses.begin() + static_cast<std::ptrdiff_t>(used),
                                     [](const auto& p) { return !p.has_value(); });
  if (missing == static_cast<std::ptrdiff_t>(used))
    throwInputError(args.poses_file, "poses", std::to_string(file_poses.size()) + " at t = " +
                    std::to_string(file_poses.front().timestamp) + " .. " + std::to_string(file_poses.back().timestamp),
                    "must include a frame of the " + std::to_string(used) + " read from " + args.sequence_dir +
                    " (t = " + std::to_string(stamps.front()) + " .. " + std::to_string(stamps[used - 1]) +
                    ") within 1 ms of its timestamp");
  if (missing > 0)
    std::fprintf(stderr, "note: %s has no pose for %lld of the %zu frames: they are skipped\n", args.poses_file.c_str(),
                 static_cast<long long>(missing), used);
  return poses;
}

}  // namespace

RunSummary runRgbdSequence(const RunArgs& args, DatasetFormat format, RunLiveSource* live) {
  args.Check();
  const auto wall_start = std::chrono::steady_clock::now();
  SequenceOptions so;
  so.camera_file = args.camera_yaml;  // the tracker's camera file also defines the loader's intrinsics
  so.camera_overrides = args.camera_overrides;
  if (args.association) so.association_file = *args.association;
  std::unique_ptr<Sequence> seq = openSequence(format, args.sequence_dir, so);
  if (seq->size() == 0) throwInputError(args.sequence_dir, "sequence has no frames");
  const PinholeIntrinsics intrinsics = seq->intrinsics();

  SlamSystemOptions sys;
  sys.mode = args.gt_poses                     ? SystemMode::kMappingGtPoses
             : !args.replay_keyframes.empty() ? SystemMode::kMappingReplay
             : args.no_mapping                ? SystemMode::kTrackingOnly
                                              : SystemMode::kSlam;
  sys.record_keyframes = args.record_keyframes;
  if (sys.mode == SystemMode::kMappingReplay) {
    // Read and checked whole before anything is written; its frames are checked against the sequence's as
    // they come (a record of another sequence stops at its first frame).
    sys.replay_log = std::make_shared<const KeyframeLog>(readKeyframeLog(args.replay_keyframes));
    sys.replay_log_path = args.replay_keyframes;
    sys.replay_camera = intrinsics;
    sys.replay_frame_loader = [&seq](size_t i) { return seq->frame(i); };
    sys.replay_options.poses = args.replay_poses == "ground-truth" ? ReplayPoses::kGroundTruth
                               : args.replay_poses == "final"      ? ReplayPoses::kFinal
                                                                   : ReplayPoses::kRecorded;
    sys.replay_options.mapping_only_seeds = args.replay_seeds == "mapping-only";
    if (sys.replay_options.poses == ReplayPoses::kGroundTruth && !seq->hasGroundTruth())
      throwInputError(args.sequence_dir, "--replay-poses ground-truth needs ground-truth poses, and this sequence has none");
  }
  sys.deterministic = args.deterministic;
  sys.device = args.device;
  sys.gt_feeder.keyframe_every = args.keyframe_every;
  sys.gt_feeder.seed_stride = args.seed_stride;
  sys.gt_feeder.seeding = args.gt_seeding == "grid" ? GtSeeding::kGrid : GtSeeding::kOrb;
  sys.final_keyframe_min_gap = args.closing_keyframe_gap;
  // --poses: each frame's pose from the given trajectory, read and matched before anything is written.
  std::optional<std::vector<std::optional<Eigen::Isometry3d>>> given_poses;
  if (!args.poses_file.empty()) {
    given_poses = posesFromFile(args, *seq);
  } else if (sys.mode == SystemMode::kMappingGtPoses && !seq->hasGroundTruth()) {
    throwInputError(args.sequence_dir, "--gt-poses needs ground-truth poses, and this sequence has none (or give --poses)");
  }
  // Frame i as the system sees it: with --poses its pose is the file's (or none), not the ground truth.
  auto loadFrame = [&seq, &given_poses](int64_t i) {
    Frame f = seq->frame(static_cast<size_t>(i));
    if (given_poses) f.T_world_cam = (*given_poses)[static_cast<size_t>(i)];
    return f;
  };

  // One read of the camera file (with its --set overrides) for the tracker; the loader read the same file with the
  // same overrides for the intrinsics. Mapping only with ORB seeding takes the tracker's extractor settings and
  // ThDepth from it too; with grid seeding only the intrinsics are needed.
  const bool tracker_reads = sys.mode == SystemMode::kSlam || sys.mode == SystemMode::kTrackingOnly ||
                             (sys.mode == SystemMode::kMappingGtPoses && sys.gt_feeder.seeding == GtSeeding::kOrb) ||
                             sys.replay_options.mapping_only_seeds;
  CameraFileOptions camera = loadCameraFile(
      args.camera_yaml, tracker_reads ? CameraFileUse::kTracking : CameraFileUse::kIntrinsics, args.camera_overrides);
  std::optional<CameraFileOptions> tracker_settings;
  if (tracker_reads) tracker_settings = camera;
  std::optional<mapper::GaussianMapperOptions> mapper_options;
  if (sys.mode != SystemMode::kTrackingOnly) {
    // The file, its --set overrides and what the run's mode implies, checked once: what mapper.yaml records.
    mapper_options = mapperOptionsForMode(
        mapper::loadGaussianMapperOptions(args.mapper_yaml, args.mapper_overrides), sys);
  } else if (!args.mapper_overrides.empty()) {
    // Still checked: a misspelt key is an error in every mode.
    mapper::GaussianMapperOptions unused;
    mapper::applyGaussianMapperOverrides(unused, args.mapper_overrides);
    std::fprintf(stderr, "note: mapper --set / --iterations-per-keyframe / --profile have no effect with --no-mapping "
                         "(the mapper does not run); they are recorded in summary.json\n");
  }
  // The run's effective camera file: every key it reads, defaults and --set overrides applied, the size and (when
  // the file gives none) the depth factor the sequence was read with, so that it reproduces the run given back.
  if (camera.camera.width == 0) camera.camera.width = intrinsics.width;
  if (camera.camera.height == 0) camera.camera.height = intrinsics.height;
  if (camera.depth_map_factor == 0) camera.depth_map_factor = seq->depthFactor();
  const std::string camera_text = cameraFileToYaml(
      camera, "# The effective camera file of a GeoGS-SLAM run (summary.json's camera_yaml names the\n"
              "# file it was read from): every key the run reads, defaults and --set overrides filled in.\n");

  // Every input is checked above, before the output directory is touched.
  const OutputDirectory out_dir(args.output_dir, args.overwrite);
  // The effective configs first: a run that stops early still says how it was configured.
  const std::string camera_out = (std::filesystem::path(args.output_dir) / "camera.yaml").string();
  const std::string mapper_out = (std::filesystem::path(args.output_dir) / "mapper.yaml").string();
  OutputFailures config_failures;
  config_failures.attempt(camera_out, [&] {
    writeFileAtomically(camera_out, [&](std::ostream& os) { os << camera_text; });
  });
  if (mapper_options)
    config_failures.attempt(mapper_out, [&] {
      writeFileAtomically(mapper_out,
                          [&](std::ostream& os) { os << mapper::gaussianMapperOptionsToYaml(*mapper_options); });
    });

  installStopSignalHandlers();
  SlamSystem system(sys, tracker_settings, mapper_options);

  const int64_t total =
      args.max_frames > 0 ? std::min<int64_t>(args.max_frames, static_cast<int64_t>(seq->size())) : static_cast<int64_t>(seq->size());
  // The viewer sees the system from now until this guard goes, before the system does.
  struct LiveAttachment {
    RunLiveSource* live;
    ~LiveAttachment() {
      if (live) live->detach();
    }
  } attachment{live};
  if (live) live->attach(&system, intrinsics, total);
  ProgressLine progress(args.quiet ? nullptr : stderr);
  RealtimePacer pacer;
  const auto loop_start = std::chrono::steady_clock::now();
  bool interrupted = false;
  std::optional<std::chrono::steady_clock::time_point> loop_end;  // set once the last frame is in
  auto progressValues = [&](int64_t frame) {
    const SystemCounters c = system.counters();
    ProgressLine::Values v;
    v.frame = frame;
    v.total_frames = total;
    const double elapsed =
        std::chrono::duration<double>(loop_end.value_or(std::chrono::steady_clock::now()) - loop_start).count();
    v.fps = elapsed > 0 ? frame / elapsed : 0;  // end-to-end frame rate (what the user sees)
    v.keyframes = c.keyframes;
    v.gaussians = c.gaussians;
    v.mapping_iterations = c.mapping_iterations;
    return v;
  };
  int64_t done = 0;
  std::optional<std::string> frame_error;
  ResourceLog resources;
  auto sampleResources = [&](bool force) {
    const SystemCounters c = system.counters();
    resources.sample(done, c.keyframes, c.gaussians, force);
  };
  sampleResources(true);
  // Frame pipeline: while frame i is tracked (or fed), workers read the next frames and extract their ORB
  // features (framePipelineDepth() in flight), so the frame rate is set by the tracker rather than by the
  // sum of the stages. Off with --realtime (a frame exists only from its timestamp on) and --deterministic
  // (single-threaded by definition); tracking results do not depend on it (the extraction is the same
  // function of the image on any thread).
  const bool pipelined = args.frame_pipeline && !args.realtime && !args.deterministic;
  std::optional<OrderedPrefetcher<PreparedFrame>> ahead;
  if (pipelined)
    ahead.emplace([&system, &loadFrame](int64_t i) { return system.prepareFrame(loadFrame(i)); }, 0,
                  total, framePipelineDepth());
  for (int64_t i = 0; i < total; ++i) {
    if (stopRequested()) {
      interrupted = true;
      break;
    }
    if (live) {
      live->waitWhilePaused();
      if (stopRequested()) {
        interrupted = true;
        break;
      }
    }
    try {
      PreparedFrame prepared;
      if (pipelined) {
        prepared = ahead->next();
      } else {
        prepared.frame = loadFrame(i);
        if (args.realtime) pacer.waitFor(prepared.frame.timestamp);
      }
      const FrameOutcome outcome = system.processFrame(prepared.frame, intrinsics, std::move(prepared.features));
      if (live) live->onFrame(outcome, prepared.frame.rgb);
    } catch (const InputError& e) {
      // A corrupt or missing file mid-sequence: stop there, but keep (and save) what the run has so far.
      frame_error = "frame " + std::to_string(i) + ": " + e.what();
      std::fprintf(stderr, "\n%s\nstopping: saving what exists...\n", frame_error->c_str());
      break;
    }
    done = i + 1;
    progress.update(progressValues(done));
    sampleResources(false);
  }
  if (stopRequested()) interrupted = true;
  loop_end = std::chrono::steady_clock::now();  // the final line's FPS excludes the mapper's tail
  ahead.reset();  // frames still being prepared (after a stop or a bad frame) finish before the shutdown
  if (interrupted && !args.quiet) std::fprintf(stderr, "\nstopping (Ctrl-C): saving what exists...\n");
  if (live) live->setPhase(interrupted || frame_error ? "stopping" : "final mapping");
  // After a bad frame the mapper stops promptly too (as on Ctrl-C): the run ends with an error.
  system.finish(interrupted || frame_error.has_value());
  if (live) live->setPhase("saving");
  // A signal during the final mapping (after the last frame was read) also makes an interrupted run.
  if (stopRequested()) interrupted = true;
  progress.finish(progressValues(done));
  OutputFailures failures = system.save(args.output_dir, intrinsics);
  failures.append(config_failures);
  sampleResources(true);  // after the final mapping and the save
  const std::string resources_out = (std::filesystem::path(args.output_dir) / "resources.csv").string();
  failures.attempt(resources_out, [&] { resources.write(resources_out); });

  const SystemCounters c = system.counters();
  RunSummary s;
  s.dataset = toString(format);
  s.sequence_dir = args.sequence_dir;
  if (!args.poses_file.empty()) s.poses_file = std::filesystem::absolute(args.poses_file).string();
  if (!args.replay_keyframes.empty()) {
    s.replay_keyframes = std::filesystem::absolute(args.replay_keyframes).string();
    s.replay_poses = args.replay_poses;
    s.replay_seeds = args.replay_seeds;
  }
  s.camera_yaml = std::filesystem::absolute(args.camera_yaml).string();
  s.mapper_yaml = args.mapper_yaml.empty() ? "" : std::filesystem::absolute(args.mapper_yaml).string();
  s.mapper_overrides = args.mapper_overrides;
  s.camera_overrides = args.camera_overrides;
  if (!config_failures.contains(camera_out)) s.effective_camera_yaml = "camera.yaml";
  if (mapper_options && !config_failures.contains(mapper_out)) s.effective_mapper_yaml = "mapper.yaml";
  s.mode = toString(sys.mode);
  s.device = args.device;
  s.deterministic = args.deterministic;
  s.realtime = args.realtime;
  s.interrupted = interrupted;
  s.error = frame_error;
  s.frames = c.frames;
  s.frames_lost = c.frames_lost;
  s.keyframes = c.keyframes;
  s.map_points = c.map_points;
  s.gaussians = c.gaussians;
  s.mapping_iterations = c.mapping_iterations;
  s.mapping_busy_seconds = c.mapping_busy_seconds;
  s.mapping_wall_seconds = c.mapping_wall_seconds;
  s.tracking_seconds_total = c.tracking_seconds_total;
  s.tracking_fps = c.tracking_seconds_total > 0 ? c.frames / c.tracking_seconds_total : 0;
  s.frame_pipeline = pipelined;
  const double loop_seconds = std::chrono::duration<double>(*loop_end - loop_start).count();
  s.frames_per_second = loop_seconds > 0 ? c.frames / loop_seconds : 0;
  s.peak_gpu_memory_bytes = c.peak_gpu_memory_bytes;
  s.map_resets = c.map_resets;
  s.closing_keyframe = c.closing_keyframe;
  int64_t posed = 0;
  for (const orb::MapSegment& m : system.mapSegments()) {
    RunSummary::MapSummary ms;
    ms.index = static_cast<int64_t>(m.map_index);
    ms.frames = static_cast<int64_t>(m.camera.size());
    ms.keyframes = static_cast<int64_t>(m.keyframes.size());
    if (!m.camera.empty()) {
      ms.first_timestamp = m.camera.front().first;
      ms.last_timestamp = m.camera.back().first;
    }
    if (seq->hasGroundTruth() && m.camera.size() >= 3) {
      try {
        Trajectory est;
        for (const auto& [t, T] : m.camera) est.push_back({t, T});
        ms.ate_rmse_m = evaluateTrajectory(seq->groundTruth(), est).ate.rmse;
      } catch (const InputError&) {
        // too few associated poses in this map: no ATE for it
      }
    }
    posed += ms.frames;
    s.maps.push_back(ms);
  }
  const bool tracked_here = sys.mode == SystemMode::kSlam || sys.mode == SystemMode::kTrackingOnly;
  if (tracked_here && s.frames > 0 && posed == 0 && !frame_error && !interrupted) {
    // Nothing to evaluate or map: say why instead of exiting 0 with empty trajectories.
    s.error = "no frame of the " + std::to_string(s.frames) +
              " got a pose: the tracker never initialised (it needs enough ORB keypoints with valid depth in one "
              "frame; blank or textureless images, a depth of 0 everywhere or a wrong RGBD.DepthMapFactor in " +
              args.camera_yaml + " do this)";
  }
  // Mapping only from the ground truth has no ATE to report (zero by construction); from --poses it is that file's.
  if ((sys.mode != SystemMode::kMappingGtPoses || given_poses) && seq->hasGroundTruth()) {
    const Trajectory est = system.cameraTrajectory();
    try {
      const TrajectoryEvalResult ev = evaluateTrajectory(seq->groundTruth(), est);
      s.ate_rmse_m = ev.ate.rmse;
      s.ate_pairs = static_cast<int64_t>(ev.matches.size());
    } catch (const InputError& e) {
      std::fprintf(stderr, "ATE not computed: %s\n", e.what());
    }
  }
  s.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  s.peak_memory_bytes = peakResidentBytes();
  s.failed_outputs = failures.list();
  const std::string summary_path = (std::filesystem::path(args.output_dir) / "summary.json").string();
  try {
    s.write(summary_path);
  } catch (const OutputError& e) {
    s.failed_outputs.push_back({e.path(), e.what()});
  }
  return s;
}

int rgbdExampleMain(int argc, char** argv, DatasetFormat format) {
  // First of all: a Ctrl-C while the files are parsed or the sequence is opened already means "stop and
  // save" (the loop then stops before its first frame), not a kill.
  installStopSignalHandlers();
  const std::string program = argc > 0 ? std::filesystem::path(argv[0]).filename().string() : "rgbd";
  RunArgs args;
  try {
    bool help = false;
    args = parseRunArgs(argc, argv, &help);
    if (help) {
      if (args.help_camera)
        std::cout << "Camera-file keys, their built-in defaults, types and meanings (--set KEY=V overrides one key;\n"
                     "the shipped files in cfg/orb_slam3/ are complete examples):\n"
                  << describeCameraFileKeys();
      else if (args.help_mapper)
        std::cout << mapper::gaussianMapperOptionsToYaml(
            mapper::GaussianMapperOptions{},
            "# Mapper keys and their built-in defaults (a mapper file names every section; --set S.K=V\n"
            "# overrides one key). The shipped files in cfg/gaussian_mapper/ document each key.\n");
      else
        std::cout << runUsage(program);
      return 0;
    }
  } catch (const InputError& e) {
    std::cerr << program << ": " << e.what() << " (" << program << " --help lists the options)\n";
    return 2;
  }
  try {
    RunSummary s;
    std::unique_ptr<LiveViewer> viewer;
    if (args.viewer) {
      LiveViewerOptions vo;
      vo.window_width = args.viewer_width;
      vo.window_height = args.viewer_height;
      vo.close_on_finish = args.viewer_close_on_finish;
      vo.screenshot_at_frame = args.viewer_screenshot_frame;
      vo.screenshot_path = args.viewer_screenshot_path;
      vo.overlays = args.viewer_overlays;
      vo.follow = args.viewer_camera;
      std::string why;
      viewer = openLiveViewer(vo, &why);
      if (!viewer) std::cerr << program << ": --viewer: " << why << "; running headless\n";
    }
    if (viewer) {
      RunLiveSource live;
      viewer->run(live, [&] {
        s = runRgbdSequence(args, format, &live);
        live.setFinished();
      });
    } else {
      s = runRgbdSequence(args, format);
    }
    std::printf("frames %lld  keyframes %lld  Gaussians %lld  mapping iterations %lld  tracking %.1f FPS  wall %.1f s  peak RSS %.0f MB\n",
                static_cast<long long>(s.frames), static_cast<long long>(s.keyframes),
                static_cast<long long>(s.gaussians), static_cast<long long>(s.mapping_iterations), s.tracking_fps,
                s.wall_seconds, static_cast<double>(s.peak_memory_bytes) / (1024.0 * 1024.0));
    if (s.ate_rmse_m) std::printf("ATE RMSE %.4f m over %lld poses\n", *s.ate_rmse_m, static_cast<long long>(s.ate_pairs));
    std::printf("outputs in %s\n", args.output_dir.c_str());
    // Last line: the summary as one JSON line for scripts.
    std::printf("%s\n", s.toJson(false).c_str());
    for (const OutputFailure& f : s.failed_outputs) std::cerr << program << ": output not written: " << f.message << "\n";
    if (s.error) {
      std::cerr << program << ": " << *s.error << "\n";
      return 2;
    }
    if (!s.failed_outputs.empty()) {
      std::cerr << program << ": " << s.failed_outputs.size() << " of the outputs could not be written (see above)\n";
      return 2;
    }
    if (s.interrupted) return stopExitCode() != 0 ? stopExitCode() : 130;
    return 0;
  } catch (const InputError& e) {
    std::cerr << program << ": " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << program << ": error: " << e.what() << "\n";
    return 1;
  }
}

}  // namespace geogs::system
