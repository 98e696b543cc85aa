// Run bookkeeping shared by the example binaries: peak memory, the terminal progress line and
// summary.json.
#pragma once

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <optional>
#include <string>
#include <vector>

#include "core/atomic_file.h"

namespace geogs::system {

/// Peak resident set size of this process in bytes (VmHWM of /proc/self/status; Linux). Returns
/// 0 where that file does not exist. This is host memory; GPU memory is reported by the mapper.
uint64_t peakResidentBytes();
/// Current resident set size in bytes (VmRSS), 0 if unknown.
uint64_t currentResidentBytes();
/// Threads of this process (/proc/self/status "Threads"), 0 if unknown.
int64_t currentThreadCount();
/// Open file descriptors of this process (entries of /proc/self/fd), 0 if unknown.
int64_t currentOpenFileCount();

/// resources.csv: the process's footprint over a run, one row about every second (and one at the end), so that
/// a long run's memory, threads and open files can be read against its map size (scripts/long_run_memory.sh).
class ResourceLog {
 public:
  struct Row {
    double seconds = 0;  ///< since the run's start
    int64_t frame = 0, keyframes = 0, gaussians = 0;
    uint64_t rss_bytes = 0;
    int64_t threads = 0, open_files = 0;
  };
  explicit ResourceLog(std::chrono::milliseconds period = std::chrono::milliseconds(1000));
  /// Adds a row if a period has passed since the last (or `force`).
  void sample(int64_t frame, int64_t keyframes, int64_t gaussians, bool force = false);
  const std::vector<Row>& rows() const { return rows_; }
  /// Writes the CSV atomically; throws OutputError.
  void write(const std::string& path) const;

 private:
  std::chrono::steady_clock::time_point start_, last_;
  std::chrono::milliseconds period_;
  std::vector<Row> rows_;
};

/// What summary.json holds: one object per run.
struct RunSummary {
  std::string dataset;           ///< "tum", "replica", "sevenscenes", "synthetic"
  std::string sequence_dir;
  std::string poses_file;  ///< --poses (absolute); empty: the run's poses are its own (SLAM) or the ground truth
  std::string replay_keyframes;  ///< --replay-keyframes (absolute); empty: not a replay
  std::string replay_poses, replay_seeds;  ///< a replay's --replay-poses / --replay-seeds (empty: not a replay)
  std::string camera_yaml;       ///< recorded so that evaluate_rendering uses the run's intrinsics
  std::string mapper_yaml;
  /// The effective configs this run wrote into its output directory (file names, "" if not written):
  /// camera.yaml (the camera file as read) and mapper.yaml (every mapper key after defaults and overrides).
  /// Given back as the two config arguments they reproduce the run (deterministic mode: byte-identical).
  std::string effective_camera_yaml, effective_mapper_yaml;
  std::vector<std::string> mapper_overrides;  ///< mapper --set assignments (and the flags that alias them), in order
  std::vector<std::string> camera_overrides;  ///< camera-file --set assignments, in order
  std::string mode;              ///< "slam", "tracking_only" (--no-mapping), "mapping_gt_poses" (--gt-poses)
  std::string device;            ///< "cpu" or "cuda"
  bool deterministic = false;
  bool realtime = false;
  bool interrupted = false;      ///< stopped by Ctrl-C (SIGINT) before the sequence ended
  /// Set when a frame could not be read or processed (bad file mid-sequence): the run stopped there, saved
  /// what it had and exits 2 with this message.
  std::optional<std::string> error;
  int64_t frames = 0;            ///< frames fed to tracking (or to the ground-truth feeder)
  int64_t frames_lost = 0;       ///< frames without a pose in CameraTrajectory_TUM.txt (while running: frames not tracked when they came)
  int64_t keyframes = 0;
  int64_t map_points = 0;        ///< sparse SLAM map points (0 without tracking)
  int64_t gaussians = 0;
  int64_t mapping_iterations = 0;
  double mapping_busy_seconds = 0;  ///< mapper time inside training iterations
  double mapping_wall_seconds = 0;  ///< mapper's first training iteration's start to its last one's end
  double tracking_seconds_total = 0;  ///< sum of per-frame tracking times
  double tracking_fps = 0;       ///< frames / tracking_seconds_total (throughput of the tracker alone)
  /// Frames were read and their ORB features extracted ahead on a worker while the previous frame was
  /// tracked (not with --realtime or --deterministic): tracking_seconds_total then excludes the extraction.
  bool frame_pipeline = false;
  double frames_per_second = 0;  ///< frames / wall time of the frame loop (reading, extraction, tracking)
  double wall_seconds = 0;       ///< first frame to everything saved
  uint64_t peak_memory_bytes = 0;      ///< host VmHWM
  int64_t peak_gpu_memory_bytes = -1;  ///< from the mapper, -1 if not applicable
  std::optional<double> ate_rmse_m;    ///< when the sequence has ground truth
  std::vector<OutputFailure> failed_outputs;  ///< outputs that could not be written (the run exits 2)
  /// One per tracker map (several after map resets; see orb::MapSegment): frames with a pose in it, its
  /// keyframes, time span and ATE against the ground truth (aligned on its own: each map has its own frame).
  struct MapSummary {
    int64_t index = 0, frames = 0, keyframes = 0;
    double first_timestamp = 0, last_timestamp = 0;
    std::optional<double> ate_rmse_m;
  };
  int64_t map_resets = 0;
  std::vector<MapSummary> maps;
  bool closing_keyframe = false;  ///< the last frame was handed to the mapper as one more keyframe
  int64_t ate_pairs = 0;

  std::string toJson(bool pretty = true) const;
  /// Writes toJson() to `path`; throws InputError naming the path if it cannot be written.
  void write(const std::string& path) const;
};

/// The progress line (frame, FPS, keyframes, Gaussians, mapping iterations). On a terminal it
/// rewrites one line with '\r' at most every `tty_period`; otherwise (a log file, CI) it prints a
/// plain line every `log_period`, so that logs stay short but show progress.
class ProgressLine {
 public:
  struct Values {
    int64_t frame = 0, total_frames = 0;
    double fps = 0;
    int64_t keyframes = 0, gaussians = 0, mapping_iterations = 0;
  };
  /// `out` is the stream written to (stderr in the binaries); `force_tty` overrides isatty().
  explicit ProgressLine(std::FILE* out, std::optional<bool> force_tty = std::nullopt,
                        std::chrono::milliseconds tty_period = std::chrono::milliseconds(200),
                        std::chrono::milliseconds log_period = std::chrono::milliseconds(10000));
  /// Prints if the period has passed (always prints the first call).
  void update(const Values& v);
  /// Prints the final state and ends the line.
  void finish(const Values& v);
  static std::string format(const Values& v);

 private:
  void print(const Values& v, bool final_line);
  std::FILE* out_;
  bool tty_;
  std::chrono::milliseconds period_;
  std::optional<std::chrono::steady_clock::time_point> last_;
  size_t last_width_ = 0;
};

}  // namespace geogs::system
