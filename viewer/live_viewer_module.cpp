// libgeogs_live_viewer.so: the live viewer behind system/live_view.h, loaded by openLiveViewer() with --viewer.
// The run's own code stays in the executable; this library reaches it only through the LiveSource interface,
// so the two never share mutable state (the stop flag, the mapper) except through those calls.
#include <GLFW/glfw3.h>

#include <atomic>
#include <cstdio>
#include <cstring>
#include <exception>
#include <thread>

#include "system/live_view.h"
#include "viewer/viewer_app.h"

namespace geogs::viewer {
namespace {

class GlLiveViewer : public system::LiveViewer {
 public:
  explicit GlLiveViewer(const system::LiveViewerOptions& options) : options_(options) {}

  void run(system::LiveSource& source, const std::function<void()>& work) override {
    std::atomic<bool> done{false}, failed{false};
    std::exception_ptr error;
    std::thread worker([&] {
      try {
        work();
      } catch (...) {
        error = std::current_exception();
        failed = true;
      }
      done = true;
    });
    try {
      ViewerAppOptions o;
      o.live = options_;
      o.title = "GeoGS-SLAM";
      ViewerApp app(source, o);
      const bool closed_by_user = app.run([&] { return done.load(); }, [&] { return failed.load(); });
      // Closing the window during the run stops it as Ctrl-C does: it saves what exists, then exits 130.
      if (closed_by_user) source.requestStop();
    } catch (const std::exception& e) {
      std::fprintf(stderr, "viewer: %s; the run goes on without a window\n", e.what());
    }
    worker.join();  // the window is gone by now: a long final save never looks like a frozen window
    if (error) std::rethrow_exception(error);
  }

 private:
  system::LiveViewerOptions options_;
};

void copyReason(const std::string& s, char* why, size_t why_size) {
  if (!why || why_size == 0) return;
  std::strncpy(why, s.c_str(), why_size - 1);
  why[why_size - 1] = '\0';
}

}  // namespace
}  // namespace geogs::viewer

extern "C" __attribute__((visibility("default"))) geogs::system::LiveViewer* geogs_create_live_viewer(
    int abi, const geogs::system::LiveViewerOptions* options, char* why, size_t why_size) {
  if (abi != geogs::system::kLiveViewerAbi) {
    geogs::viewer::copyReason("viewer library ABI " + std::to_string(geogs::system::kLiveViewerAbi) +
                                  " does not match the program's " + std::to_string(abi) + " (rebuild both)",
                              why, why_size);
    return nullptr;
  }
  // GLFW needs a display; finding out now lets the program say so and run headless before it starts.
  if (!glfwInit()) {
    const char* d = nullptr;
    glfwGetError(&d);
    geogs::viewer::copyReason(std::string("cannot initialise GLFW: ") + (d ? d : "no display?"), why, why_size);
    return nullptr;
  }
  try {
    return new geogs::viewer::GlLiveViewer(*options);
  } catch (const std::exception& e) {
    geogs::viewer::copyReason(e.what(), why, why_size);
    return nullptr;
  }
}
