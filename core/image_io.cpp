#include "core/image_io.h"

#include <png.h>

#include <cmath>
#include <csetjmp>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <memory>
#include <vector>

#include "core/atomic_file.h"
#include "core/error.h"

// stb is compiled here with static linkage (STB_*_STATIC) so that another module defining the
// implementation cannot collide with these symbols.
#define STB_IMAGE_STATIC
#define STB_IMAGE_IMPLEMENTATION
#define STBI_ONLY_PNG
#define STBI_ONLY_JPEG
#define STB_IMAGE_WRITE_STATIC
#define STB_IMAGE_WRITE_IMPLEMENTATION
#if defined(__GNUC__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wunused-function"
#pragma GCC diagnostic ignored "-Wmissing-field-initializers"
#pragma GCC diagnostic ignored "-Wsign-compare"
#pragma GCC diagnostic ignored "-Wdouble-promotion"
#pragma GCC diagnostic ignored "-Wcast-align"
#pragma GCC diagnostic ignored "-Wimplicit-fallthrough"
#pragma GCC diagnostic ignored "-Wnull-dereference"
#endif
#include <stb_image.h>
#include <stb_image_write.h>
#if defined(__GNUC__)
#pragma GCC diagnostic pop
#endif

namespace geogs {
namespace {

enum class FileKind { kPng, kJpeg };

std::vector<unsigned char> readWholeFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  if (!in) throwInputError(path, "cannot open image file (missing or unreadable)");
  const std::streamoff size = in.tellg();
  if (size < 0) throwInputError(path, "cannot determine the file size (not a regular file?)");
  if (size == 0) throwInputError(path, "image file is empty");
  std::vector<unsigned char> bytes(static_cast<size_t>(size));
  in.seekg(0);
  if (!in.read(reinterpret_cast<char*>(bytes.data()), size))
    throwInputError(path, "I/O error while reading image file");
  return bytes;
}

// Recognises the format by its signature and checks that the file is complete: stb_image decodes
// truncated JPEGs without complaint (it pads missing entropy data with zeros), so the end markers
// are checked explicitly.
// stb_image 2.27 (Debian 12's libstb-dev) trusts the 16 code counts of a JPEG Huffman table (DHT): counts that
// sum to more than 256 write past its 257-entry symbol tables (found by tests/fuzz/fuzz_image.cpp; stb 2.28
// refuses them). Every table stb could read is therefore checked here first, read exactly as stb reads it
// (bytes past the end of the file read as 0, as stb's reader returns).
void checkJpegHuffmanTable(const std::string& path, const std::vector<unsigned char>& b, size_t length_at) {
  auto at = [&](size_t i) -> int { return i < b.size() ? b[i] : 0; };
  long left = ((at(length_at) << 8) | at(length_at + 1)) - 2;  // stb: L = get16 - 2, then tables while L > 0
  size_t c = length_at + 2;
  while (left > 0) {
    const int q = at(c);
    if ((q >> 4) > 1 || (q & 15) > 3) return;  // stb refuses the segment here ("bad DHT header")
    long codes = 0;
    for (size_t i = 1; i <= 16; ++i) codes += at(c + i);
    if (codes > 256)
      throwInputError(path, "JPEG Huffman table (DHT) at byte " + std::to_string(length_at - 2) + " codes", codes,
                      "must be at most 256 (corrupt JPEG)");
    c += 17 + static_cast<size_t>(codes);
    left -= 17 + codes;
  }
}

// Finds every DHT segment stb_image may read. Before the first scan the marker segments are walked (an APPn or
// COM payload may hold any bytes, FF C4 included, so it is skipped by its length; junk between segments is
// skipped byte by byte, as stb does); from the first scan on (or wherever the walk stopped) stb finds markers by
// scanning for FF, so every FF C4 there is taken as a DHT marker. In a valid JPEG entropy-coded data never holds
// FF C4 (0xFF is stuffed as FF 00), so this refuses no valid file.
void checkJpegHuffmanTables(const std::string& path, const std::vector<unsigned char>& b) {
  const size_t n = b.size();
  size_t p = 2;  // after SOI
  while (p < n) {
    if (b[p] != 0xFF) {
      ++p;
      continue;
    }
    while (p < n && b[p] == 0xFF) ++p;  // fill bytes
    if (p >= n) break;
    const unsigned char m = b[p++];
    if (m == 0xDA || m == 0xD9 || p + 2 > n) break;  // SOS (a scan follows), EOI, or no length left
    if (m == 0xC4) checkJpegHuffmanTable(path, b, p);
    const size_t length = (static_cast<size_t>(b[p]) << 8) | b[p + 1];
    if (length < 2) break;
    p += length;
  }
  for (size_t i = p > 0 ? p - 1 : 0; i + 1 < n; ++i)
    if (b[i] == 0xFF && b[i + 1] == 0xC4) checkJpegHuffmanTable(path, b, i + 2);
}

FileKind checkSignatureAndEnd(const std::string& path, const std::vector<unsigned char>& b) {
  static const unsigned char kPngSig[8] = {0x89, 'P', 'N', 'G', 0x0D, 0x0A, 0x1A, 0x0A};
  if (b.size() >= 8 && std::memcmp(b.data(), kPngSig, 8) == 0) {
    // A PNG ends with the 12-byte IEND chunk: length 0, "IEND", CRC AE 42 60 82.
    static const unsigned char kIend[12] = {0, 0, 0, 0, 'I', 'E', 'N', 'D', 0xAE, 0x42, 0x60, 0x82};
    if (b.size() < 8 + 12 || std::memcmp(b.data() + b.size() - 12, kIend, 12) != 0)
      throwInputError(path, "truncated or corrupt PNG (no IEND chunk at the end of the file)");
    return FileKind::kPng;
  }
  if (b.size() >= 3 && b[0] == 0xFF && b[1] == 0xD8 && b[2] == 0xFF) {
    // A JPEG ends with the EOI marker FF D9. Some writers append a few padding bytes, so the last
    // 32 bytes are searched; inside entropy-coded data 0xFF is always byte-stuffed (FF 00), so a
    // truncated stream cannot end in a spurious EOI.
    const size_t kTail = 32;
    const size_t start = b.size() > kTail ? b.size() - kTail : 0;
    bool has_end = false;
    for (size_t i = b.size() - 1; i > start && !has_end; --i) has_end = b[i - 1] == 0xFF && b[i] == 0xD9;
    if (!has_end) throwInputError(path, "truncated or corrupt JPEG (no end-of-image marker FF D9)");
    checkJpegHuffmanTables(path, b);
    return FileKind::kJpeg;
  }
  throwInputError(path, "not a PNG or JPEG file (unknown signature)");
}

struct StbFree {
  void operator()(void* p) const { stbi_image_free(p); }
};

/// The rule a header's size breaks (empty when it is acceptable): `limits`, or a decoded size that no file
/// of `file_bytes` bytes can hold. Checked before the decoder allocates its output.
std::string headerSizeProblem(int width, int height, int decoded_bytes_per_pixel, size_t file_bytes,
                              const ImageReadLimits& limits) {
  if ((limits.expected_width > 0 && width != limits.expected_width) ||
      (limits.expected_height > 0 && height != limits.expected_height))
    return "must equal the camera's " + std::to_string(limits.expected_width) + "x" +
           std::to_string(limits.expected_height);
  const double decoded = static_cast<double>(width) * height * decoded_bytes_per_pixel;
  if (width <= 0 || height <= 0 || decoded > kMaxDecodedBytesPerFileByte * static_cast<double>(file_bytes))
    return "is impossible for a file of " + std::to_string(file_bytes) + " bytes (corrupt header)";
  return "";
}

[[noreturn]] void throwHeaderSize(const std::string& path, int width, int height, const std::string& rule) {
  throwInputError(path, "image size", std::to_string(width) + "x" + std::to_string(height), rule);
}

}  // namespace

namespace {

// ---------------------------------------------------------------------------------------------
// PNG decoding through libpng (zlib's inflate is ~2-3x faster than stb_image's). libpng reports
// errors by longjmp: the function that calls setjmp owns no objects with destructors, everything
// it fills lives in the caller.
// ---------------------------------------------------------------------------------------------

struct PngReadState {
  const unsigned char* data = nullptr;
  size_t size = 0, pos = 0;
  std::string error;
};

void pngReadErrorFn(png_structp png, png_const_charp msg) {
  auto* st = static_cast<PngReadState*>(png_get_error_ptr(png));
  st->error = msg ? msg : "unknown libpng error";
  png_longjmp(png, 1);
}
void pngReadWarningFn(png_structp, png_const_charp) {}
void pngReadFromMemory(png_structp png, png_bytep out, png_size_t len) {
  auto* st = static_cast<PngReadState*>(png_get_io_ptr(png));
  if (st->pos + len > st->size) png_error(png, "unexpected end of data (truncated file)");
  std::memcpy(out, st->data + st->pos, len);
  st->pos += len;
}

enum class PngTarget { kRgb8, kGray16 };

struct PngDecoded {
  int width = 0, height = 0;
  int file_bit_depth = 0, file_color_type = 0;
  std::vector<unsigned char> pixels;  ///< RGB8, or host-endian uint16 for kGray16
  std::vector<png_bytep> rows;
  bool wrong_kind = false;  ///< kGray16 requested but the file is not single-channel 16-bit
  /// Set by the caller, checked against the header before the pixel buffer is allocated.
  const ImageReadLimits* limits = nullptr;
  size_t file_bytes = 0;
  int decoded_bytes_per_pixel = 3;
  std::string size_problem;  ///< set when the header's size was refused (decodePngRaw returns false)
};

/// Header size problems are reported through out->size_error (the caller throws): the size check must
/// run between png_read_info and the allocation, inside the setjmp frame.
bool decodePngRaw(PngReadState* st, PngTarget target, PngDecoded* out) {
  png_structp png = png_create_read_struct(PNG_LIBPNG_VER_STRING, st, pngReadErrorFn, pngReadWarningFn);
  if (!png) {
    st->error = "png_create_read_struct failed";
    return false;
  }
  png_infop info = png_create_info_struct(png);
  if (!info) {
    png_destroy_read_struct(&png, nullptr, nullptr);
    st->error = "png_create_info_struct failed";
    return false;
  }
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_read_struct(&png, &info, nullptr);
    return false;
  }
  png_set_read_fn(png, st, pngReadFromMemory);
  png_read_info(png, info);
  out->width = static_cast<int>(png_get_image_width(png, info));
  out->height = static_cast<int>(png_get_image_height(png, info));
  out->file_bit_depth = png_get_bit_depth(png, info);
  out->file_color_type = png_get_color_type(png, info);
  if (out->limits) {
    out->size_problem =
        headerSizeProblem(out->width, out->height, out->decoded_bytes_per_pixel, out->file_bytes, *out->limits);
    if (!out->size_problem.empty()) {
      png_destroy_read_struct(&png, &info, nullptr);
      return false;
    }
  }
  const int ct = out->file_color_type, bd = out->file_bit_depth;
  int channels = 3, bytes_per_sample = 1;
  if (target == PngTarget::kGray16) {
    if (bd != 16 || ct != PNG_COLOR_TYPE_GRAY) {
      out->wrong_kind = true;
      png_destroy_read_struct(&png, &info, nullptr);
      return false;
    }
    const uint16_t probe = 1;
    if (*reinterpret_cast<const unsigned char*>(&probe) == 1) png_set_swap(png);  // PNG is big-endian
    channels = 1;
    bytes_per_sample = 2;
  } else {
    if (ct == PNG_COLOR_TYPE_PALETTE) png_set_palette_to_rgb(png);
    if (ct == PNG_COLOR_TYPE_GRAY && bd < 8) png_set_expand_gray_1_2_4_to_8(png);
    if (bd == 16) png_set_strip_16(png);  // keep the high byte, as documented in image_io.h
    if (ct == PNG_COLOR_TYPE_GRAY || ct == PNG_COLOR_TYPE_GRAY_ALPHA) png_set_gray_to_rgb(png);
    if (ct & PNG_COLOR_MASK_ALPHA) png_set_strip_alpha(png);
  }
  png_set_interlace_handling(png);
  png_read_update_info(png, info);
  const size_t rowbytes = png_get_rowbytes(png, info);
  const size_t expected = static_cast<size_t>(out->width) * channels * bytes_per_sample;
  if (rowbytes != expected) png_error(png, "unexpected row size after conversion");
  out->pixels.resize(rowbytes * static_cast<size_t>(out->height));
  out->rows.resize(static_cast<size_t>(out->height));
  for (int y = 0; y < out->height; ++y) out->rows[static_cast<size_t>(y)] = out->pixels.data() + rowbytes * y;
  png_read_image(png, out->rows.data());
  png_read_end(png, nullptr);
  png_destroy_read_struct(&png, &info, nullptr);
  return true;
}

}  // namespace

ImageFileInfo readImageInfo(const std::string& path) {
  const std::vector<unsigned char> bytes = readWholeFile(path);
  checkSignatureAndEnd(path, bytes);
  ImageFileInfo info;
  const int len = static_cast<int>(bytes.size());
  if (!stbi_info_from_memory(bytes.data(), len, &info.width, &info.height, &info.channels))
    throwInputError(path, std::string("corrupt image header: ") + stbi_failure_reason());
  info.is_16bit = stbi_is_16_bit_from_memory(bytes.data(), len) != 0;
  return info;
}

ImageRGB8 readImageRGB8(const std::string& path, const ImageReadLimits& limits) {
  const std::vector<unsigned char> bytes = readWholeFile(path);
  if (checkSignatureAndEnd(path, bytes) == FileKind::kPng) {
    PngReadState st{bytes.data(), bytes.size(), 0, {}};
    PngDecoded d;
    d.limits = &limits;
    d.file_bytes = bytes.size();
    d.decoded_bytes_per_pixel = 3;
    if (!decodePngRaw(&st, PngTarget::kRgb8, &d)) {
      if (!d.size_problem.empty()) throwHeaderSize(path, d.width, d.height, d.size_problem);
      throwInputError(path, "cannot decode PNG: " + st.error);
    }
    ImageRGB8 img(d.width, d.height, 3);
    std::memcpy(img.data(), d.pixels.data(), img.size());
    return img;
  }
  int w = 0, h = 0, n = 0;
  if (!stbi_info_from_memory(bytes.data(), static_cast<int>(bytes.size()), &w, &h, &n))
    throwInputError(path, std::string("corrupt image header: ") + stbi_failure_reason());
  const std::string problem = headerSizeProblem(w, h, 3, bytes.size(), limits);
  if (!problem.empty()) throwHeaderSize(path, w, h, problem);
  // JPEG through stb. Desired 3 channels: stb replicates gray.
  std::unique_ptr<unsigned char, StbFree> px(
      stbi_load_from_memory(bytes.data(), static_cast<int>(bytes.size()), &w, &h, &n, 3));
  if (!px) throwInputError(path, std::string("cannot decode image: ") + stbi_failure_reason());
  ImageRGB8 img(w, h, 3);
  std::memcpy(img.data(), px.get(), img.size());
  return img;
}

ImageU16 readPNG16(const std::string& path, const ImageReadLimits& limits) {
  const std::vector<unsigned char> bytes = readWholeFile(path);
  if (checkSignatureAndEnd(path, bytes) != FileKind::kPng)
    throwInputError(path, "expected a 16-bit PNG, got a JPEG");
  PngReadState st{bytes.data(), bytes.size(), 0, {}};
  PngDecoded d;
  d.limits = &limits;
  d.file_bytes = bytes.size();
  d.decoded_bytes_per_pixel = 2;
  if (!decodePngRaw(&st, PngTarget::kGray16, &d)) {
    if (!d.size_problem.empty()) throwHeaderSize(path, d.width, d.height, d.size_problem);
    if (d.wrong_kind) {
      if (d.file_bit_depth != 16)
        throwInputError(path, "bit depth", d.file_bit_depth, "must be 16 (a depth PNG stores 16-bit samples)");
      throwInputError(path, "color type", d.file_color_type, "must be 0 (single-channel gray 16-bit depth PNG)");
    }
    throwInputError(path, "cannot decode PNG: " + st.error);
  }
  ImageU16 img(d.width, d.height, 1);
  std::memcpy(img.data(), d.pixels.data(), img.size() * sizeof(uint16_t));
  return img;
}

ImageF readDepthPNG16(const std::string& path, double depth_scale, const ImageReadLimits& limits) {
  if (!(std::isfinite(depth_scale) && depth_scale > 0))
    throwInputError(path, "depth_scale", depth_scale, "must be finite and > 0");
  const ImageU16 raw = readPNG16(path, limits);
  ImageF depth(raw.width(), raw.height(), 1, 0.0f);
  const double inv = 1.0 / depth_scale;
  const uint16_t* src = raw.data();
  float* dst = depth.data();
  for (size_t i = 0; i < raw.size(); ++i) {
    const uint16_t v = src[i];
    // 0: no return (all datasets); 65535: 7-Scenes' "invalid" marker.
    dst[i] = (v == 0 || v == 65535) ? 0.0f : static_cast<float>(v * inv);
  }
  return depth;
}

namespace {

void checkWritable(const std::string& path, const Image<uint8_t>& image, const char* what) {
  if (image.empty() || image.width() <= 0 || image.height() <= 0)
    throwInputError(path, std::string("cannot write an empty image as ") + what);
}

}  // namespace

void writePNGGray(const std::string& path, const Image<uint8_t>& gray) {
  if (gray.channels() != 1) throwInputError(path, "channels", gray.channels(), "must be 1 for a gray PNG");
  writePNG(path, gray);
}

void writeJPEG(const std::string& path, const Image<uint8_t>& image, int quality) {
  checkWritable(path, image, "JPEG");
  const int c = image.channels();
  if (c != 1 && c != 3) throwInputError(path, "channels", c, "must be 1 or 3 for a JPEG");
  if (quality < 1 || quality > 100) throwInputError(path, "quality", quality, "must be in [1, 100]");
  AtomicOutputFile file(path);
  if (!stbi_write_jpg(file.tempPath().c_str(), image.width(), image.height(), c, image.data(), quality))
    throw OutputError(path, path + ": cannot write JPEG (directory missing or not writable, or disk full?)");
  file.commit();
}

namespace {

struct PngWriteError {
  std::string message;
};

void pngErrorFn(png_structp png, png_const_charp msg) {
  auto* err = static_cast<PngWriteError*>(png_get_error_ptr(png));
  err->message = msg ? msg : "unknown libpng error";
  png_longjmp(png, 1);
}
void pngWarningFn(png_structp, png_const_charp) {}

// All C++ objects with destructors live outside this function: libpng reports errors by
// longjmp, which must not skip destructors.
bool writePngRaw(FILE* fp, int width, int height, int bit_depth, int color_type, int level, PngWriteError* err,
                 std::vector<png_bytep>* rows) {
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, err, pngErrorFn, pngWarningFn);
  if (!png) {
    err->message = "png_create_write_struct failed";
    return false;
  }
  png_infop info = png_create_info_struct(png);
  if (!info) {
    png_destroy_write_struct(&png, nullptr);
    err->message = "png_create_info_struct failed";
    return false;
  }
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    return false;
  }
  png_init_io(png, fp);
  png_set_compression_level(png, level);
  png_set_IHDR(png, info, static_cast<png_uint_32>(width), static_cast<png_uint_32>(height), bit_depth, color_type,
               PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_write_info(png, info);
  png_write_image(png, rows->data());
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
  return true;
}

}  // namespace

void writePNG16(const std::string& path, const ImageU16& image, int compression_level) {
  if (image.empty()) throwInputError(path, "cannot write an empty image as 16-bit PNG");
  if (image.channels() != 1) throwInputError(path, "channels", image.channels(), "must be 1 for a 16-bit PNG");
  if (compression_level < 0 || compression_level > 9)
    throwInputError(path, "compression_level", compression_level, "must be in [0, 9]");
  // PNG stores 16-bit samples big-endian.
  std::vector<uint16_t> be(image.size());
  const uint16_t* src = image.data();
  for (size_t i = 0; i < be.size(); ++i) {
    const uint16_t v = src[i];
    unsigned char* p = reinterpret_cast<unsigned char*>(&be[i]);
    p[0] = static_cast<unsigned char>(v >> 8);
    p[1] = static_cast<unsigned char>(v & 0xFF);
  }
  std::vector<png_bytep> rows(static_cast<size_t>(image.height()));
  for (int y = 0; y < image.height(); ++y)
    rows[static_cast<size_t>(y)] = reinterpret_cast<png_bytep>(be.data() + static_cast<size_t>(y) * image.width());
  AtomicOutputFile file(path);
  FILE* fp = std::fopen(file.tempPath().c_str(), "wb");
  if (!fp) throw OutputError(path, path + ": cannot open for writing (directory missing or not writable?)");
  PngWriteError err;
  const bool ok = writePngRaw(fp, image.width(), image.height(), 16, PNG_COLOR_TYPE_GRAY, compression_level, &err, &rows);
  const bool closed = std::fclose(fp) == 0;
  if (!ok) throw OutputError(path, path + ": libpng error while writing: " + err.message);
  if (!closed) throw OutputError(path, path + ": I/O error while closing file (disk full?)");
  file.commit();
}

void writePNG(const std::string& path, const Image<uint8_t>& image, int compression_level) {
  checkWritable(path, image, "PNG");
  const int c = image.channels();
  if (c != 1 && c != 3 && c != 4) throwInputError(path, "channels", c, "must be 1, 3 or 4 for an 8-bit PNG");
  if (compression_level < 0 || compression_level > 9)
    throwInputError(path, "compression_level", compression_level, "must be in [0, 9]");
  const int type = c == 1 ? PNG_COLOR_TYPE_GRAY : c == 3 ? PNG_COLOR_TYPE_RGB : PNG_COLOR_TYPE_RGBA;
  std::vector<png_bytep> rows(static_cast<size_t>(image.height()));
  Image<uint8_t> copy = image;  // libpng takes non-const row pointers
  for (int y = 0; y < image.height(); ++y)
    rows[static_cast<size_t>(y)] = copy.data() + static_cast<size_t>(y) * image.width() * c;
  AtomicOutputFile file(path);
  FILE* fp = std::fopen(file.tempPath().c_str(), "wb");
  if (!fp) throw OutputError(path, path + ": cannot open for writing (directory missing or not writable?)");
  PngWriteError err;
  const bool ok = writePngRaw(fp, image.width(), image.height(), 8, type, compression_level, &err, &rows);
  const bool closed = std::fclose(fp) == 0;
  if (!ok) throw OutputError(path, path + ": libpng error while writing: " + err.message);
  if (!closed) throw OutputError(path, path + ": I/O error while closing file (disk full?)");
  file.commit();
}

void writeDepthPNG16(const std::string& path, const ImageF& depth_m, double depth_scale) {
  if (!(std::isfinite(depth_scale) && depth_scale > 0))
    throwInputError(path, "depth_scale", depth_scale, "must be finite and > 0");
  if (depth_m.channels() != 1) throwInputError(path, "channels", depth_m.channels(), "must be 1 for depth");
  ImageU16 raw(depth_m.width(), depth_m.height(), 1, 0);
  const float* src = depth_m.data();
  uint16_t* dst = raw.data();
  for (size_t i = 0; i < depth_m.size(); ++i) {
    const float d = src[i];
    if (!std::isfinite(d) || d <= 0.0f) continue;  // invalid -> 0
    const double r = std::round(static_cast<double>(d) * depth_scale);
    if (r > 65534.0)
      throwInputError(path, "depth", d,
                      "exceeds the 16-bit range at this depth_scale (max " + std::to_string(65534.0 / depth_scale) +
                          " m)");
    dst[i] = static_cast<uint16_t>(r);
  }
  writePNG16(path, raw);
}

}  // namespace geogs
