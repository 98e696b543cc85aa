// The tracker's camera file for a generated sequence: the generator's camera.yaml (intrinsics, depth factor)
// plus the ORB-SLAM3 RGB-D parameters (ORBextractor.*, Stereo.*, Camera.fps, Camera.RGB) of the repository's
// Kinect camera file, as the end-to-end tests use it.
#pragma once

#include <filesystem>
#include <fstream>
#include <string>

#include "tests/support/shell.h"

namespace geogs::test {

inline std::string trackerCameraText(const std::filesystem::path& generated_camera_yaml) {
  std::string text = readFile(generated_camera_yaml) + "\n";
  std::ifstream ref(std::string(GEOGS_SOURCE_DIR) + "/cfg/orb_slam3/sevenscenes.yaml");
  std::string line;
  while (std::getline(ref, line))
    if (line.rfind("ORBextractor.", 0) == 0 || line.rfind("Stereo.", 0) == 0 || line.rfind("Camera.fps", 0) == 0 ||
        line.rfind("Camera.RGB", 0) == 0)
      text += line + "\n";
  return text;
}

}  // namespace geogs::test
