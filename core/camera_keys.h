// The keys of a camera file (ORB-SLAM3's settings format, and the ORB-SLAM2 names it grew from), checked
// once, strictly, before any value is read, by every reader of the file (the sequence loader's intrinsics
// and the tracker's settings). A misspelt key must not be ignored in silence: `Tracking.DenseDepthWeigth`
// would run without the dense term, `Camera1.RollingShutterReadut` without the compensation.
//
// Rules, each reported as "<file>:<line>: <key> = <value>: <rule>":
//  * every top-level key is known: one this project reads (our extensions included), or one that only
//    configures something this project does not have (Viewer.*, the Atlas file names); anything else, in
//    a namespace we read (Camera., Camera1., Stereo., RGBD., ORBextractor., Tracking., File.) or not, is an
//    error with the closest known key as a suggestion;
//  * ORB-SLAM3 keys that would change its behaviour but that this project does not implement (Camera.newWidth,
//    System.thFarPoints, Camera2.*, IMU.*, ...) are errors: a calibration that relies on them would silently
//    run differently here;
//  * a key given twice is an error (YAML readers keep one of the two without a word);
//  * integers are decimal: a number with a leading zero ("0320") is refused, since some readers take it as
//    octal (208) and others as 320.
#pragma once

#include <string>

namespace geogs {

/// Checks `text` (the file as read, before normalisation) from file `where`. Throws InputError.
void checkCameraFileKeys(const std::string& text, const std::string& where);

}  // namespace geogs
