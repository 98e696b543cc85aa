// Shared by the fuzz targets: the readers under test take file paths (as the programs call them), so each
// input is written to a per-process scratch file first; and one rule for what counts as a finding.
//
// A target returns normally when the reader accepts the input or refuses it with geogs::InputError (the
// project's documented error type, core/error.h; OutputError derives from it). Anything else leaves the
// target: another exception type (std::bad_alloc, a yaml-cpp exception, std::out_of_range, ...) reaches
// libFuzzer as an uncaught exception, and a property check that fails calls fuzzFail(), which aborts. Both
// are findings, as are sanitizer reports, crashes and hangs.
#pragma once

#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>

namespace geogs::fuzz {

/// Directory for scratch files: $TMPDIR or /tmp, one name per process (parallel fuzz jobs do not collide).
inline std::string scratchPath(const std::string& name) {
  const char* tmp = std::getenv("TMPDIR");
  return std::string(tmp && *tmp ? tmp : "/tmp") + "/geogs_fuzz_" + std::to_string(::getpid()) + "_" + name;
}

/// Writes `size` bytes to `path` (replacing it); aborts if it cannot, since then nothing is being tested.
inline void writeBytes(const std::string& path, const uint8_t* data, size_t size) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  out.close();
  if (!out) {
    std::fprintf(stderr, "fuzz: cannot write scratch file %s\n", path.c_str());
    std::abort();
  }
}

/// A broken property of an accepted input: a finding.
[[noreturn]] inline void fuzzFail(const std::string& what) {
  std::fprintf(stderr, "fuzz property violated: %s\n", what.c_str());
  std::abort();
}

}  // namespace geogs::fuzz
