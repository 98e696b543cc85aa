#include "system/run_stats.h"

#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "core/atomic_file.h"
#include "core/build_info.h"
#include "core/error.h"
#include "core/json.h"

namespace geogs::system {
namespace {

// The number on the "<Key>:   <n> [kB]" line of /proc/self/status (0 if absent).
uint64_t procStatusValue(const std::string& key) {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.compare(0, key.size(), key) == 0 && line.size() > key.size() && line[key.size()] == ':') {
      std::istringstream is(line.substr(key.size() + 1));
      uint64_t v = 0;
      is >> v;
      return v;
    }
  }
  return 0;
}

}  // namespace

uint64_t peakResidentBytes() { return procStatusValue("VmHWM") * 1024; }
uint64_t currentResidentBytes() { return procStatusValue("VmRSS") * 1024; }
int64_t currentThreadCount() { return static_cast<int64_t>(procStatusValue("Threads")); }

int64_t currentOpenFileCount() {
  std::error_code ec;
  int64_t n = 0;
  for (std::filesystem::directory_iterator it("/proc/self/fd", ec), end; !ec && it != end; it.increment(ec)) ++n;
  return n > 0 ? n - 1 : 0;  // the iterator's own descriptor is one of them
}

ResourceLog::ResourceLog(std::chrono::milliseconds period)
    : start_(std::chrono::steady_clock::now()), last_(start_ - period), period_(period) {}

void ResourceLog::sample(int64_t frame, int64_t keyframes, int64_t gaussians, bool force) {
  const auto now = std::chrono::steady_clock::now();
  if (!force && now - last_ < period_) return;
  last_ = now;
  Row r;
  r.seconds = std::chrono::duration<double>(now - start_).count();
  r.frame = frame, r.keyframes = keyframes, r.gaussians = gaussians;
  r.rss_bytes = currentResidentBytes();
  r.threads = currentThreadCount();
  r.open_files = currentOpenFileCount();
  rows_.push_back(r);
}

void ResourceLog::write(const std::string& path) const {
  writeFileAtomically(path, [&](std::ostream& os) {
    os << "seconds,frame,keyframes,gaussians,rss_bytes,threads,open_files\n";
    char buf[160];
    for (const Row& r : rows_) {
      std::snprintf(buf, sizeof(buf), "%.3f,%lld,%lld,%lld,%llu,%lld,%lld\n", r.seconds, static_cast<long long>(r.frame),
                    static_cast<long long>(r.keyframes), static_cast<long long>(r.gaussians),
                    static_cast<unsigned long long>(r.rss_bytes), static_cast<long long>(r.threads),
                    static_cast<long long>(r.open_files));
      os << buf;
    }
  });
}

std::string RunSummary::toJson(bool pretty) const {
  JsonWriter w(pretty);
  w.beginObject();
  w.field("dataset", dataset).field("sequence_dir", sequence_dir).field("poses_file", poses_file);
  w.field("replay_keyframes", replay_keyframes).field("replay_poses", replay_poses).field("replay_seeds", replay_seeds);
  w.field("camera_yaml", camera_yaml);
  w.field("mapper_yaml", mapper_yaml);
  w.field("effective_camera_yaml", effective_camera_yaml).field("effective_mapper_yaml", effective_mapper_yaml);
  w.key("mapper_overrides").beginArray();
  for (const std::string& o : mapper_overrides) w.value(o);
  w.endArray();
  w.key("camera_overrides").beginArray();
  for (const std::string& o : camera_overrides) w.value(o);
  w.endArray();
  const BuildInfo& b = buildInfo();
  w.key("build").beginObject().field("commit", b.commit).field("tree_dirty", b.tree_dirty);
  w.field("build_type", b.build_type).field("cuda_kernels", b.cuda_kernels).field("mapper_cuda", b.mapper_cuda);
  w.field("compiler", b.compiler);
  w.field("cxx_flags", b.cxx_flags).endObject();
  w.field("mode", mode).field("device", device);
  w.field("deterministic", deterministic).field("realtime", realtime).field("interrupted", interrupted);
  w.field("frames", frames).field("frames_lost", frames_lost).field("keyframes", keyframes);
  w.field("map_points", map_points).field("gaussians", gaussians).field("mapping_iterations", mapping_iterations);
  w.field("mapping_busy_seconds", mapping_busy_seconds).field("mapping_wall_seconds", mapping_wall_seconds);
  // Mapping throughput: per busy second (the loop's own speed) and per wall second of the training window
  // (what the schedule got, including waits for keyframes and message handling).
  w.key("mapping_iterations_per_second").beginObject();
  w.key("busy");
  if (mapping_busy_seconds > 0) w.value(mapping_iterations / mapping_busy_seconds); else w.null();
  w.key("wall");
  if (mapping_wall_seconds > 0) w.value(mapping_iterations / mapping_wall_seconds); else w.null();
  w.endObject();
  w.field("tracking_seconds_total", tracking_seconds_total).field("tracking_fps", tracking_fps);
  w.field("frame_pipeline", frame_pipeline).field("frames_per_second", frames_per_second);
  w.field("wall_time_s", wall_seconds);
  w.field("peak_memory_bytes", static_cast<unsigned long long>(peak_memory_bytes));
  w.field("peak_memory_mb", static_cast<double>(peak_memory_bytes) / (1024.0 * 1024.0));
  w.field("peak_gpu_memory_bytes", static_cast<long long>(peak_gpu_memory_bytes));
  w.key("ate_rmse_m");
  if (ate_rmse_m) w.value(*ate_rmse_m); else w.null();
  w.field("ate_pairs", ate_pairs);
  w.field("map_resets", map_resets).field("closing_keyframe", closing_keyframe);
  w.key("maps").beginArray();
  for (const MapSummary& m : maps) {
    w.beginObject().field("map", m.index).field("frames", m.frames).field("keyframes", m.keyframes);
    w.field("first_timestamp", m.first_timestamp).field("last_timestamp", m.last_timestamp);
    w.key("ate_rmse_m");
    if (m.ate_rmse_m) w.value(*m.ate_rmse_m); else w.null();
    w.endObject();
  }
  w.endArray();
  w.key("error");
  if (error) w.value(*error); else w.null();
  w.key("failed_outputs").beginArray();
  for (const OutputFailure& f : failed_outputs) w.beginObject().field("path", f.path).field("error", f.message).endObject();
  w.endArray();
  w.endObject();
  return w.str();
}

void RunSummary::write(const std::string& path) const {
  writeFileAtomically(path, [&](std::ostream& out) { out << toJson() << '\n'; });
}

ProgressLine::ProgressLine(std::FILE* out, std::optional<bool> force_tty, std::chrono::milliseconds tty_period,
                           std::chrono::milliseconds log_period)
    : out_(out), tty_(force_tty ? *force_tty : (out != nullptr && isatty(fileno(out)) != 0)),
      period_(tty_ ? tty_period : log_period) {}

std::string ProgressLine::format(const Values& v) {
  char buf[256];
  std::snprintf(buf, sizeof(buf), "frame %lld/%lld | %.1f FPS | keyframes %lld | Gaussians %lld | mapping iters %lld",
                static_cast<long long>(v.frame), static_cast<long long>(v.total_frames), v.fps,
                static_cast<long long>(v.keyframes), static_cast<long long>(v.gaussians),
                static_cast<long long>(v.mapping_iterations));
  return buf;
}

void ProgressLine::update(const Values& v) {
  if (out_ == nullptr) return;
  auto now = std::chrono::steady_clock::now();
  if (last_ && now - *last_ < period_) return;
  last_ = now;
  print(v, false);
}

void ProgressLine::finish(const Values& v) {
  if (out_ == nullptr) return;
  print(v, true);
}

void ProgressLine::print(const Values& v, bool final_line) {
  std::string s = format(v);
  if (tty_) {
    // Pad with blanks so a shorter line fully overwrites the previous one.
    std::string padded = s;
    if (padded.size() < last_width_) padded.append(last_width_ - padded.size(), ' ');
    last_width_ = s.size();
    std::fprintf(out_, "\r%s%s", padded.c_str(), final_line ? "\n" : "");
  } else {
    std::fprintf(out_, "%s\n", s.c_str());
  }
  std::fflush(out_);
}

}  // namespace geogs::system
