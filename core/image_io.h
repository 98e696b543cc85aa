// Image file input/output without OpenCV: PNG reading and writing through libpng (chunk CRCs are
// verified, so corrupted data is an error rather than a silently wrong image), JPEG decoding
// through stb_image and JPEG writing through stb_image_write.
//
// Every function throws geogs::InputError naming the file on a missing, unreadable, corrupt or
// truncated file, or on an image of the wrong kind (e.g. an 8-bit PNG where 16-bit depth is expected).
#pragma once

#include <cstdint>
#include <string>

#include "core/image.h"

namespace geogs {

using ImageU16 = Image<uint16_t>;  ///< raw 16-bit samples (e.g. depth PNG before scaling)

/// Width/height/channels of an image file from its header only (no decoding).
struct ImageFileInfo {
  int width = 0;
  int height = 0;
  int channels = 0;  ///< as stored in the file (1 gray, 2 gray+alpha, 3 RGB, 4 RGBA)
  bool is_16bit = false;
};
ImageFileInfo readImageInfo(const std::string& path);

/// What a reader accepts, checked from the header before any pixel buffer is allocated. Whatever the
/// limits, a header whose decoded size exceeds kMaxDecodedBytesPerFileByte times the file's length is
/// refused: no PNG (deflate's ratio is at most 1032:1) or JPEG of that length decodes to that much, so
/// such a header is corrupt or hostile (a 370-byte PNG claiming 100000 x 100000 pixels).
struct ImageReadLimits {
  int expected_width = 0;   ///< > 0: the image must have this width (a sequence's camera)
  int expected_height = 0;  ///< > 0: and this height
};
inline constexpr double kMaxDecodedBytesPerFileByte = 2048.0;
/// Reads a PNG or JPEG as 8-bit RGB. Grayscale is replicated to R=G=B, alpha is dropped
/// (not blended), 16-bit PNG samples are reduced to their high byte.
ImageRGB8 readImageRGB8(const std::string& path, const ImageReadLimits& limits = {});

/// Reads a single-channel 16-bit PNG with its raw values.
ImageU16 readPNG16(const std::string& path, const ImageReadLimits& limits = {});

/// Reads a 16-bit depth PNG and converts it to metres: depth = raw / depth_scale, where
/// depth_scale is the number of raw units per metre (TUM 5000, Replica 6553.5, 7-Scenes 1000).
/// Raw 0 and 65535 are "no measurement" (7-Scenes uses 65535) and become 0.
ImageF readDepthPNG16(const std::string& path, double depth_scale, const ImageReadLimits& limits = {});

/// Writes an 8-bit PNG with 1 (gray), 3 (RGB) or 4 (RGBA) channels (libpng; zlib level 0..9,
/// 3 is ~3x faster than the default 6 at ~10 % larger files).
void writePNG(const std::string& path, const Image<uint8_t>& image, int compression_level = 3);
/// Alias of writePNG for a 1-channel image (checks the channel count).
void writePNGGray(const std::string& path, const Image<uint8_t>& gray);
/// Writes a baseline JPEG (1 or 3 channels); quality in [1, 100].
void writeJPEG(const std::string& path, const Image<uint8_t>& image, int quality = 95);
/// Writes a single-channel 16-bit PNG (network byte order, as the PNG standard requires).
/// compression_level: zlib level 0..9 (1 is fast and still much smaller than raw).
void writePNG16(const std::string& path, const ImageU16& image, int compression_level = 1);
/// Writes depth in metres as a 16-bit PNG with raw = round(depth * depth_scale). Depth <= 0 or
/// non-finite is written as 0 (invalid). Depth whose raw value would exceed 65534 throws (65535 is
/// reserved for "invalid" by 7-Scenes, so it is never written for a valid depth).
void writeDepthPNG16(const std::string& path, const ImageF& depth_m, double depth_scale);

}  // namespace geogs
