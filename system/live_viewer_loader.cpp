// openLiveViewer: the only place a run touches the viewer library, and only with --viewer. dlopen keeps GL,
// GLFW and ImGui out of the process otherwise (the example binaries do not link them).
#include <dlfcn.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>

#include "system/live_view.h"

namespace geogs::system {

namespace {

std::string viewerLibraryPath() {
  if (const char* env = std::getenv("GEOGS_VIEWER_LIBRARY"); env && *env) return env;
  // Installed beside the binaries: <build>/bin/<exe> -> <build>/lib/libgeogs_live_viewer.so.
  std::error_code ec;
  const std::filesystem::path exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (ec) return "libgeogs_live_viewer.so";
  return (exe.parent_path().parent_path() / "lib" / "libgeogs_live_viewer.so").string();
}

}  // namespace

std::unique_ptr<LiveViewer> openLiveViewer(const LiveViewerOptions& options, std::string* why) {
  options.Check();
  const char* display = std::getenv("DISPLAY");
  const char* wayland = std::getenv("WAYLAND_DISPLAY");
  if ((!display || !*display) && (!wayland || !*wayland)) {
    *why = "no display (DISPLAY and WAYLAND_DISPLAY are unset)";
    return nullptr;
  }
  const std::string path = viewerLibraryPath();
  if (!std::filesystem::exists(path)) {
    *why = "this build has no viewer (" + path +
           " is missing: configure with GLFW, GLM and Dear ImGui installed, GEOGS_WITH_VIEWER=AUTO or ON)";
    return nullptr;
  }
  // Never closed: the window's objects and the GL driver's threads live until the process exits.
  void* handle = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
  if (!handle) {
    const char* err = dlerror();
    *why = std::string("cannot load the viewer library: ") + (err ? err : path);
    return nullptr;
  }
  auto create = reinterpret_cast<CreateLiveViewerFn>(dlsym(handle, kCreateLiveViewerSymbol));
  if (!create) {
    *why = path + " has no " + kCreateLiveViewerSymbol;
    return nullptr;
  }
  char reason[512] = {0};
  LiveViewer* viewer = create(kLiveViewerAbi, &options, reason, sizeof(reason));
  if (!viewer) {
    *why = reason[0] ? reason : "the viewer could not open its window";
    return nullptr;
  }
  return std::unique_ptr<LiveViewer>(viewer);
}

}  // namespace geogs::system
