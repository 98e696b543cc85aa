// Fuzz target: PNG / JPEG decoding (core/image_io.cpp: signature and end checks, the header size checks,
// libpng for PNG, stb_image for JPEG) through every reader the loaders use. Properties of what is accepted:
// the decoded size obeys the documented header bound (width * height * bytes per pixel <= 2048 x the file's
// length, image_io.h), a sequence's expected size is enforced, and the header reader agrees with the decoders.
#include <string>

#include "core/error.h"
#include "core/image_io.h"
#include "tests/fuzz/fuzz_util.h"

namespace {

using namespace geogs;

void checkBound(int w, int h, int bytes_per_pixel, size_t file_size, const char* reader) {
  if (w <= 0 || h <= 0 ||
      static_cast<double>(w) * h * bytes_per_pixel > kMaxDecodedBytesPerFileByte * static_cast<double>(file_size))
    fuzz::fuzzFail(std::string(reader) + " accepted " + std::to_string(w) + "x" + std::to_string(h) +
                   " from a file of " + std::to_string(file_size) + " bytes");
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string path = fuzz::scratchPath("image");
  fuzz::writeBytes(path, data, size);
  bool have_info = false;
  ImageFileInfo info;
  try {
    info = readImageInfo(path);
    have_info = true;
  } catch (const InputError&) {
  }
  try {
    const ImageRGB8 rgb = readImageRGB8(path);
    checkBound(rgb.width(), rgb.height(), 3, size, "readImageRGB8");
    if (rgb.channels() != 3) fuzz::fuzzFail("readImageRGB8 returned a non-RGB image");
    if (have_info && (info.width != rgb.width() || info.height != rgb.height()))
      fuzz::fuzzFail("readImageInfo and readImageRGB8 disagree on the size");
    // A sequence's frame: the camera's size is enforced from the header.
    ImageReadLimits other;
    other.expected_width = rgb.width() + 1;
    other.expected_height = rgb.height();
    try {
      readImageRGB8(path, other);
      fuzz::fuzzFail("readImageRGB8 accepted an image wider than the expected width");
    } catch (const InputError&) {
    }
  } catch (const InputError&) {
  }
  try {
    const ImageU16 raw = readPNG16(path);
    checkBound(raw.width(), raw.height(), 2, size, "readPNG16");
    if (have_info && (info.width != raw.width() || info.height != raw.height()))
      fuzz::fuzzFail("readImageInfo and readPNG16 disagree on the size");
    const ImageF depth = readDepthPNG16(path, 5000.0);
    for (size_t i = 0; i < depth.size(); ++i)
      if (!(depth.data()[i] >= 0.0f && depth.data()[i] <= 65535.0f / 5000.0f))
        fuzz::fuzzFail("readDepthPNG16 returned a depth outside [0, 65535 / scale]");
  } catch (const InputError&) {
  }
  return 0;
}
