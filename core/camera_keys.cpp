#include "core/camera_keys.h"

#include <algorithm>
#include <iterator>
#include <cctype>
#include <map>
#include <string_view>
#include <vector>

#include "core/error.h"

namespace geogs {
namespace {

/// Keys a reader of this project reads (core/camera_yaml.cpp, orb_slam3/settings.cpp).
constexpr std::string_view kRead[] = {
    "File.version", "Camera.type", "Camera.width", "Camera.height", "Camera.fps", "Camera.RGB",
    "Camera1.fx", "Camera1.fy", "Camera1.cx", "Camera1.cy", "Camera1.k1", "Camera1.k2", "Camera1.p1",
    "Camera1.p2", "Camera1.k3", "Camera1.RollingShutterReadout",
    // ORB-SLAM2 names of the same values
    "Camera.fx", "Camera.fy", "Camera.cx", "Camera.cy", "Camera.k1", "Camera.k2", "Camera.p1", "Camera.p2",
    "Camera.k3", "Camera.bf", "ThDepth", "DepthMapFactor",
    "Stereo.ThDepth", "Stereo.b", "RGBD.DepthMapFactor", "RGBD.DepthNoiseCoeff", "Tracking.DenseDepthWeight",
    "ORBextractor.nFeatures", "ORBextractor.scaleFactor", "ORBextractor.nLevels", "ORBextractor.iniThFAST",
    "ORBextractor.minThFAST"};

/// Keys (or, ending in '.', namespaces) that configure what this project does not have and that change
/// nothing it computes: accepted and ignored.
constexpr std::string_view kIgnored[] = {"Viewer.", "System.SaveAtlasToFile", "System.LoadAtlasFromFile"};

/// ORB-SLAM3 keys (or namespaces) that change its results and that this project does not implement.
constexpr std::string_view kUnsupported[] = {
    "Camera.newWidth", "Camera.newHeight", "Camera.imageScale", "System.thFarPoints", "Camera2.", "IMU.",
    "Stereo.T_c1_c2", "Camera1.k4"};

bool matches(std::string_view pattern, const std::string& key) {
  if (!pattern.empty() && pattern.back() == '.') return key.compare(0, pattern.size(), pattern) == 0;
  return key == pattern;
}

size_t editDistance(const std::string& a, std::string_view b) {
  std::vector<size_t> row(b.size() + 1);
  for (size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (size_t i = 1; i <= a.size(); ++i) {
    size_t diag = row[0];
    row[0] = i;
    for (size_t j = 1; j <= b.size(); ++j) {
      const size_t up = row[j];
      const bool same = std::tolower(static_cast<unsigned char>(a[i - 1])) == std::tolower(static_cast<unsigned char>(b[j - 1]));
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diag + (same ? 0 : 1)});
      diag = up;
    }
  }
  return row[b.size()];
}

std::string suggestion(const std::string& key) {
  std::string_view best;
  size_t best_d = 4;  // further than 3 edits is no longer a misspelling
  for (std::string_view k : kRead) {
    const size_t d = editDistance(key, k);
    if (d < best_d) {
      best_d = d;
      best = k;
    }
  }
  return best.empty() ? std::string() : " (did you mean " + std::string(best) + "?)";
}

std::string trim(const std::string& s) {
  const size_t a = s.find_first_not_of(" \t\r");
  if (a == std::string::npos) return "";
  const size_t b = s.find_last_not_of(" \t\r");
  return s.substr(a, b - a + 1);
}

}  // namespace

void checkCameraFileKeys(const std::string& text, const std::string& where) {
  std::map<std::string, int> seen;  // key -> line
  int line_no = 0;
  size_t pos = 0;
  while (pos <= text.size()) {
    const size_t eol = text.find('\n', pos);
    const std::string line = text.substr(pos, eol == std::string::npos ? std::string::npos : eol - pos);
    pos = eol == std::string::npos ? text.size() + 1 : eol + 1;
    ++line_no;
    // Top-level entries only: nested lines (an opencv-matrix's rows/cols/data) are indented.
    if (line.empty() || line[0] == ' ' || line[0] == '\t' || line[0] == '#' || line[0] == '%' || line[0] == '-')
      continue;
    const std::string at = where + ":" + std::to_string(line_no);
    // YAML's explicit key ("? [a, b]" with ": value" on the next line) would pass the checks below unseen
    // (no colon on its line, an empty key on the next) and reach the readers as a non-scalar key.
    if (line[0] == '?')
      throwInputError(at, "key", trim(line), "must be a plain 'Key: value' line (YAML '?' keys are not camera-file keys)");
    const size_t colon = line.find(':');
    if (colon == std::string::npos) continue;  // not a key line; the YAML reader reports what it is
    const std::string key = trim(line.substr(0, colon));
    std::string value = trim(line.substr(colon + 1));
    if (const size_t hash = value.find(" #"); hash != std::string::npos) value = trim(value.substr(0, hash));
    if (key.empty()) continue;
    if (auto it = seen.find(key); it != seen.end())
      throwInputError(at, key, value, "appears twice (also on line " + std::to_string(it->second) + "): keep one");
    seen[key] = line_no;

    const bool known = std::find(std::begin(kRead), std::end(kRead), key) != std::end(kRead);
    for (std::string_view u : kUnsupported)
      if (matches(u, key))
        throwInputError(at, key, value,
                        "changes ORB-SLAM3's behaviour and is not supported here (remove it, or use a camera "
                        "file without it)");
    bool ignored = false;
    for (std::string_view i : kIgnored) ignored = ignored || matches(i, key);
    if (!known && !ignored) throwInputError(at, key, value, "is not a known key" + suggestion(key));

    // Decimal integers only: "0320" is 320 to one reader and octal 208 to another.
    std::string digits = value;
    if (!digits.empty() && (digits[0] == '+' || digits[0] == '-')) digits = digits.substr(1);
    if (digits.size() > 1 && digits[0] == '0' &&
        std::all_of(digits.begin(), digits.end(), [](char c) { return std::isdigit(static_cast<unsigned char>(c)); }))
      throwInputError(at, key, value, "must be written in decimal without a leading 0 (some readers take it as octal)");
  }
}

}  // namespace geogs
