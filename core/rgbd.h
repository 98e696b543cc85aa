// The RGB-D geometry both sides of the system share (the tracker publishes keyframes with it, the
// ground-truth feeder of mapping-only runs builds its keyframes with it), so that SLAM and mapping-only
// runs hand the mapper the same images by construction.
#pragma once

#include <cstdint>

#include "core/camera.h"
#include "core/image.h"

namespace geogs {

/// Undistorts an RGB-D pair to the pinhole model of `intrinsics` with zero distortion: each output pixel
/// samples the input at the forward-distorted location (OpenCV's k1 k2 p1 p2 k3 model), bilinear for
/// colour, nearest for depth (interpolating depth across edges would invent geometry). Out-of-image
/// samples become black / 0 (invalid). `valid` (optional) receives 255 where the output pixel has a source
/// inside the input image, 0 in the black border the undistortion leaves; it is left empty when the camera
/// has no distortion (every pixel valid). Returns the undistorted intrinsics.
PinholeIntrinsics undistortRgbd(const PinholeIntrinsics& intrinsics, ImageRGB8& rgb, ImageF& depth,
                                Image<uint8_t>* valid = nullptr);

}  // namespace geogs
