// Fuzz target: the camera file (ORB-SLAM3 settings format, core/camera_file.h) through its one reader, for both
// uses: the sequence loaders' (readCameraYaml, intrinsics) and the tracker's (loadCameraFile, everything).
// Accepted files must give what the rest of the pipeline relies on (PinholeIntrinsics::check holds), and the
// effective file written from accepted settings must read back to the same text (the run-reproduction promise).
#include <cmath>
#include <string>

#include "core/camera_file.h"
#include "core/error.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace geogs;
  static const std::string path = fuzz::scratchPath("camera.yaml");
  fuzz::writeBytes(path, data, size);
  try {
    const CameraFile cf = readCameraYaml(path);
    const PinholeIntrinsics& k = cf.intrinsics;
    if (!(std::isfinite(k.fx) && k.fx > 0 && std::isfinite(k.fy) && k.fy > 0 && std::isfinite(k.cx) &&
          std::isfinite(k.cy)))
      fuzz::fuzzFail("readCameraYaml accepted a non-finite or non-positive focal length / centre");
    if (k.width < 0 || k.height < 0 || k.width > 65536 || k.height > 65536)
      fuzz::fuzzFail("readCameraYaml accepted a size outside [0, 65536]");
    if (cf.depth_factor && !(*cf.depth_factor > 0 && std::isfinite(*cf.depth_factor)))
      fuzz::fuzzFail("readCameraYaml accepted a depth factor that is not finite and > 0");
  } catch (const InputError&) {
  }
  try {
    const CameraFileOptions s = loadCameraFile(path);
    s.Check();  // what it returns passed Check(); checking again must not throw
    const std::string written = cameraFileToYaml(s);
    if (cameraFileToYaml(parseCameraFile(written, "effective.yaml")) != written)
      fuzz::fuzzFail("the effective camera file of accepted settings does not read back to itself");
  } catch (const InputError&) {
  }
  return 0;
}
