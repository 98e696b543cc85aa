#include "system/live_view.h"

#include "core/error.h"

namespace geogs::system {

const char* toString(TrackingStatus status) {
  switch (status) {
    case TrackingStatus::kNotInitialized: return "not initialised";
    case TrackingStatus::kTracking: return "tracking";
    case TrackingStatus::kLost: return "lost";
    case TrackingStatus::kRelocalized: return "relocalised";
    case TrackingStatus::kGroundTruth: return "ground truth";
  }
  return "?";
}

void LiveViewerOptions::Check() const {
  const char* s = "LiveViewerOptions";
  GEOGS_CHECK_OPTION(s, *this, window_width, window_width >= 64 && window_width <= 16384, "in [64, 16384]");
  GEOGS_CHECK_OPTION(s, *this, window_height, window_height >= 64 && window_height <= 16384, "in [64, 16384]");
  GEOGS_CHECK_OPTION(s, *this, screenshot_at_frame, screenshot_at_frame >= -1, ">= -1");
  GEOGS_CHECK_OPTION(s, *this, screenshot_path, screenshot_at_frame < 0 || !screenshot_path.empty(),
                     "set when screenshot_at_frame >= 0");
  GEOGS_CHECK_OPTION(s, *this, follow, follow == "follow" || follow == "orbit" || follow == "fly",
                     "'follow', 'orbit' or 'fly'");
}

}  // namespace geogs::system
