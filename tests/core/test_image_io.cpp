#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>

#include <unistd.h>

#include "tests/support/input_error.h"
#include "core/error.h"
#include "core/image_io.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;
using namespace geogs;

namespace {

std::string tempDir() {
  return test::tempDir(std::string("image_io_") + ::testing::UnitTest::GetInstance()->current_test_info()->name())
      .string();
}

ImageRGB8 randomImage(int w, int h, int c, unsigned seed) {
  std::mt19937 rng(seed);
  ImageRGB8 img(w, h, c);
  for (auto& v : img.vector()) v = static_cast<uint8_t>(rng() & 0xFF);
  return img;
}

void truncateFile(const std::string& path, double keep_fraction) {
  const auto size = fs::file_size(path);
  fs::resize_file(path, static_cast<uintmax_t>(static_cast<double>(size) * keep_fraction));
}

using geogs::test::inputErrorOf;

}  // namespace

TEST(ImageIO, PngRgbRoundTripIsExact) {
  const std::string dir = tempDir();
  const ImageRGB8 img = randomImage(37, 23, 3, 1);
  writePNG(dir + "/a.png", img);
  const ImageRGB8 back = readImageRGB8(dir + "/a.png");
  ASSERT_EQ(back.width(), 37);
  ASSERT_EQ(back.height(), 23);
  ASSERT_EQ(back.channels(), 3);
  EXPECT_EQ(back.vector(), img.vector());
  const ImageFileInfo info = readImageInfo(dir + "/a.png");
  EXPECT_EQ(info.width, 37);
  EXPECT_EQ(info.channels, 3);
  EXPECT_FALSE(info.is_16bit);
}

TEST(ImageIO, GrayIsReplicatedAndAlphaDropped) {
  const std::string dir = tempDir();
  const ImageRGB8 gray = randomImage(16, 9, 1, 2);
  writePNGGray(dir + "/g.png", gray);
  const ImageRGB8 g3 = readImageRGB8(dir + "/g.png");
  for (int y = 0; y < 9; ++y)
    for (int x = 0; x < 16; ++x)
      for (int c = 0; c < 3; ++c) ASSERT_EQ(g3.at(x, y, c), gray.at(x, y));
  const ImageRGB8 rgba = randomImage(8, 5, 4, 3);
  writePNG(dir + "/a.png", rgba);
  const ImageRGB8 rgb = readImageRGB8(dir + "/a.png");
  for (int y = 0; y < 5; ++y)
    for (int x = 0; x < 8; ++x)
      for (int c = 0; c < 3; ++c) ASSERT_EQ(rgb.at(x, y, c), rgba.at(x, y, c));
}

TEST(ImageIO, Png16RoundTripPreservesEveryValueIncludingByteOrder) {
  const std::string dir = tempDir();
  ImageU16 raw(256, 3, 1);
  // Every high byte and low byte combination appears: 0x0000..0xFFFF in steps of 257 plus odd values.
  for (int x = 0; x < 256; ++x) {
    raw.at(x, 0) = static_cast<uint16_t>(x * 257);
    raw.at(x, 1) = static_cast<uint16_t>(0x1234 + x);
    raw.at(x, 2) = static_cast<uint16_t>(65535 - x);
  }
  writePNG16(dir + "/d.png", raw);
  const ImageU16 back = readPNG16(dir + "/d.png");
  EXPECT_EQ(back.vector(), raw.vector());
  EXPECT_TRUE(readImageInfo(dir + "/d.png").is_16bit);
}

TEST(ImageIO, DepthMetresRoundTripAndInvalidMarkers) {
  const std::string dir = tempDir();
  const double scale = 5000.0;
  ImageF depth(10, 4, 1, 0.0f);
  for (int x = 0; x < 10; ++x) {
    depth.at(x, 0) = 0.5f + 0.37f * static_cast<float>(x);
    depth.at(x, 1) = 0.0f;                      // invalid stays invalid
    depth.at(x, 2) = -1.0f;                     // negative -> invalid
    depth.at(x, 3) = std::nanf("");             // NaN -> invalid
  }
  writeDepthPNG16(dir + "/d.png", depth, scale);
  const ImageF back = readDepthPNG16(dir + "/d.png", scale);
  for (int x = 0; x < 10; ++x) {
    // Quantisation: raw = round(d * scale), so |error| <= 0.5 / scale.
    EXPECT_NEAR(back.at(x, 0), depth.at(x, 0), 0.5 / scale + 1e-7);
    EXPECT_EQ(back.at(x, 1), 0.0f);
    EXPECT_EQ(back.at(x, 2), 0.0f);
    EXPECT_EQ(back.at(x, 3), 0.0f);
  }
  // 65535 is the 7-Scenes "invalid" marker.
  ImageU16 raw(2, 1, 1);
  raw.at(0, 0) = 65535;
  raw.at(1, 0) = 1234;
  writePNG16(dir + "/r.png", raw);
  const ImageF d2 = readDepthPNG16(dir + "/r.png", 1000.0);
  EXPECT_EQ(d2.at(0, 0), 0.0f);
  EXPECT_FLOAT_EQ(d2.at(1, 0), 1.234f);
}

TEST(ImageIO, JpegRoundTripIsCloseAtHighQuality) {
  const std::string dir = tempDir();
  // Smooth image (JPEG is meant for those): error must be small.
  ImageRGB8 img(64, 48, 3);
  for (int y = 0; y < 48; ++y)
    for (int x = 0; x < 64; ++x)
      for (int c = 0; c < 3; ++c) img.at(x, y, c) = static_cast<uint8_t>((x * 3 + y * 2 + c * 40) % 256 / 2 + 60);
  writeJPEG(dir + "/a.jpg", img, 95);
  const ImageRGB8 back = readImageRGB8(dir + "/a.jpg");
  ASSERT_EQ(back.width(), 64);
  double err = 0;
  for (size_t i = 0; i < img.size(); ++i) err += std::abs(int(back.vector()[i]) - int(img.vector()[i]));
  EXPECT_LT(err / static_cast<double>(img.size()), 3.0);
}

TEST(ImageIO, ReadsSharedRealImages) {
  const std::string root = GEOGS_SHARED_DATA;
  if (!fs::exists(root + "/7scenes-redkitchen-0000-0399/frame-000000.color.jpg")) GTEST_SKIP() << "no shared data";
  const ImageRGB8 rgb = readImageRGB8(root + "/7scenes-redkitchen-0000-0399/frame-000000.color.jpg");
  EXPECT_EQ(rgb.width(), 640);
  EXPECT_EQ(rgb.height(), 480);
  const ImageU16 raw = readPNG16(root + "/7scenes-redkitchen-0000-0399/frame-000000.depth.png");
  const ImageF d = readDepthPNG16(root + "/7scenes-redkitchen-0000-0399/frame-000000.depth.png", 1000.0);
  size_t valid = 0, marked = 0;
  for (size_t i = 0; i < raw.size(); ++i) {
    const uint16_t r = raw.vector()[i];
    if (r == 0 || r == 65535) {
      ++marked;
      ASSERT_EQ(d.vector()[i], 0.0f);
    } else {
      ++valid;
      ASSERT_FLOAT_EQ(d.vector()[i], static_cast<float>(r / 1000.0));
      ASSERT_GT(d.vector()[i], 0.2f);  // a Kinect v1 measures from ~0.4 m ...
      ASSERT_LT(d.vector()[i], 10.0f);  // ... to a few metres
    }
  }
  EXPECT_GT(valid, raw.size() / 2);
  const ImageRGB8 tum = readImageRGB8(root + "/tum-fr2-desk-2frames/rgb/1.png");
  EXPECT_EQ(tum.width(), 640);
  const ImageF tum_d = readDepthPNG16(root + "/tum-fr2-desk-2frames/depth/1.png", 5000.0);
  EXPECT_EQ(tum_d.height(), 480);
}

TEST(ImageIOErrors, MissingEmptyGarbageAndTruncatedFilesNameTheFile) {
  const std::string dir = tempDir();
  const std::string missing = dir + "/nope.png";
  EXPECT_NE(inputErrorOf([&] { readImageRGB8(missing); }).find(missing), std::string::npos);

  { std::ofstream(dir + "/empty.png"); }
  EXPECT_NE(inputErrorOf([&] { readImageRGB8(dir + "/empty.png"); }).find("empty"), std::string::npos);

  { std::ofstream(dir + "/text.png") << "this is not an image at all"; }
  EXPECT_NE(inputErrorOf([&] { readImageRGB8(dir + "/text.png"); }).find("not a PNG or JPEG"), std::string::npos);

  writePNG(dir + "/t.png", randomImage(64, 64, 3, 4));
  truncateFile(dir + "/t.png", 0.6);
  const std::string e1 = inputErrorOf([&] { readImageRGB8(dir + "/t.png"); });
  EXPECT_NE(e1.find(dir + "/t.png"), std::string::npos) << e1;
  EXPECT_NE(e1.find("truncated"), std::string::npos) << e1;

  writeJPEG(dir + "/t.jpg", randomImage(64, 64, 3, 5), 90);
  truncateFile(dir + "/t.jpg", 0.6);
  const std::string e2 = inputErrorOf([&] { readImageRGB8(dir + "/t.jpg"); });
  EXPECT_NE(e2.find("truncated"), std::string::npos) << e2;

  ImageU16 raw(32, 32, 1, 1000);
  writePNG16(dir + "/d.png", raw);
  truncateFile(dir + "/d.png", 0.5);
  EXPECT_NE(inputErrorOf([&] { readDepthPNG16(dir + "/d.png", 5000.0); }).find("truncated"), std::string::npos);
}

TEST(ImageIOErrors, CorruptedPngDataFailsItsCrc) {
  const std::string dir = tempDir();
  ImageU16 raw(64, 64, 1, 0);
  for (size_t i = 0; i < raw.size(); ++i) raw.vector()[i] = static_cast<uint16_t>(i * 37);
  writePNG16(dir + "/d.png", raw);
  // Flip one byte in the middle of the file (inside the IDAT data): the length and the IEND
  // trailer are intact; libpng rejects it (zlib/filter check or the chunk CRC, whichever fires
  // first) instead of returning a wrong image.
  std::fstream f(dir + "/d.png", std::ios::in | std::ios::out | std::ios::binary);
  const auto size = static_cast<std::streamoff>(fs::file_size(dir + "/d.png"));
  f.seekg(size / 2);
  char c = 0;
  f.read(&c, 1);
  c = static_cast<char>(c ^ 0x5A);
  f.seekp(size / 2);
  f.write(&c, 1);
  f.close();
  const std::string e = inputErrorOf([&] { readPNG16(dir + "/d.png"); });
  EXPECT_NE(e.find(dir + "/d.png"), std::string::npos) << e;
  EXPECT_NE(e.find("cannot decode PNG"), std::string::npos) << e;
}

TEST(ImageIOErrors, WrongKindOfImageForDepth) {
  const std::string dir = tempDir();
  writePNG(dir + "/rgb.png", randomImage(8, 8, 3, 6));
  EXPECT_NE(inputErrorOf([&] { readDepthPNG16(dir + "/rgb.png", 5000.0); }).find("bit depth"), std::string::npos);
  writeJPEG(dir + "/rgb.jpg", randomImage(8, 8, 3, 6));
  EXPECT_NE(inputErrorOf([&] { readPNG16(dir + "/rgb.jpg"); }).find("JPEG"), std::string::npos);
  ImageU16 raw(4, 4, 1, 7);
  writePNG16(dir + "/d.png", raw);
  EXPECT_NE(inputErrorOf([&] { readDepthPNG16(dir + "/d.png", std::nan("")); }).find("depth_scale"), std::string::npos);
  EXPECT_NE(inputErrorOf([&] { readDepthPNG16(dir + "/d.png", 0.0); }).find("depth_scale"), std::string::npos);
}

TEST(ImageIOErrors, WritingOutOfRangeOrToMissingDirectory) {
  const std::string dir = tempDir();
  ImageF far(2, 2, 1, 20.0f);  // 20 m * 5000 > 65534
  EXPECT_NE(inputErrorOf([&] { writeDepthPNG16(dir + "/far.png", far, 5000.0); }).find("16-bit range"), std::string::npos);
  EXPECT_THROW(writePNG(dir + "/no/such/dir/a.png", randomImage(4, 4, 3, 1)), InputError);
  EXPECT_THROW(writePNG16(dir + "/no/such/dir/a.png", ImageU16(4, 4, 1)), InputError);
  EXPECT_THROW(writePNG(dir + "/e.png", ImageRGB8()), InputError);
  EXPECT_THROW(writeJPEG(dir + "/q.jpg", randomImage(4, 4, 3, 1), 0), InputError);
}

namespace {

std::string slurpBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}
void spit(const std::string& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary) << bytes;
}
void putBe32(std::string& s, size_t at, uint32_t v) {
  for (int i = 0; i < 4; ++i) s[at + static_cast<size_t>(i)] = static_cast<char>((v >> (24 - 8 * i)) & 0xFF);
}
/// The PNG chunk CRC (ISO 3309 / ITU-T V.42, as the PNG specification defines it), written here so that
/// the patched header is valid and only the size check can refuse it.
uint32_t pngCrc(const std::string& bytes) {
  uint32_t c = 0xFFFFFFFFu;
  for (unsigned char b : bytes) {
    c ^= b;
    for (int k = 0; k < 8; ++k) c = (c & 1) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
  }
  return c ^ 0xFFFFFFFFu;
}
/// A copy of a PNG file whose IHDR claims w x h (CRC fixed up). IHDR: bytes 8..33 of every PNG.
std::string pngClaiming(const std::string& png, uint32_t w, uint32_t h) {
  std::string s = png;
  putBe32(s, 16, w);
  putBe32(s, 20, h);
  putBe32(s, 29, pngCrc(s.substr(12, 17)));  // CRC over "IHDR" + its 13 data bytes
  return s;
}

}  // namespace

TEST(ImageIO, HeaderSizesAreCheckedBeforeAnyAllocation) {
  // A few hundred bytes that claim 100000 x 100000 pixels (30 GB decoded) must be refused from the header,
  // naming the file and the size, not end the run with std::bad_alloc.
  const std::string dir = tempDir();
  writePNG(dir + "/small.png", randomImage(16, 12, 3, 4));
  const std::string huge = dir + "/huge.png";
  spit(huge, pngClaiming(slurpBytes(dir + "/small.png"), 100000, 100000));
  const std::string e = inputErrorOf([&] { readImageRGB8(huge); });
  EXPECT_NE(e.find(huge), std::string::npos) << e;
  EXPECT_NE(e.find("100000x100000"), std::string::npos) << e;
  EXPECT_NE(e.find("impossible for a file of"), std::string::npos) << e;

  ImageU16 d(16, 12, 1, 1000);
  writePNG16(dir + "/depth.png", d);
  const std::string huge16 = dir + "/huge16.png";
  spit(huge16, pngClaiming(slurpBytes(dir + "/depth.png"), 100000, 100000));
  const std::string e16 = inputErrorOf([&] { readDepthPNG16(huge16, 1000.0); });
  EXPECT_NE(e16.find("100000x100000"), std::string::npos) << e16;

  // JPEG: the size lives in the SOF0 segment (FF C0, length, precision, height, width), unprotected.
  writeJPEG(dir + "/small.jpg", randomImage(16, 12, 3, 5), 90);
  std::string jpg = slurpBytes(dir + "/small.jpg");
  const size_t sof = jpg.find("\xFF\xC0");
  ASSERT_NE(sof, std::string::npos);
  jpg[sof + 5] = jpg[sof + 7] = static_cast<char>(0xFF);  // height and width high bytes: 65k x 65k
  spit(dir + "/huge.jpg", jpg);
  const std::string ej = inputErrorOf([&] { readImageRGB8(dir + "/huge.jpg"); });
  EXPECT_NE(ej.find("impossible for a file of"), std::string::npos) << ej;

  // A sequence's reader also knows the camera's size: another size is refused from the header.
  ImageReadLimits camera;
  camera.expected_width = 640;
  camera.expected_height = 480;
  const std::string es = inputErrorOf([&] { readImageRGB8(dir + "/small.png", camera); });
  EXPECT_NE(es.find("16x12"), std::string::npos) << es;
  EXPECT_NE(es.find("must equal the camera's 640x480"), std::string::npos) << es;
  EXPECT_NE(inputErrorOf([&] { readDepthPNG16(dir + "/depth.png", 1000.0, camera); }).find("640x480"), std::string::npos);
  // The genuine files still read.
  EXPECT_EQ(readImageRGB8(dir + "/small.png").width(), 16);
  EXPECT_EQ(readDepthPNG16(dir + "/depth.png", 1000.0).height(), 12);
}

TEST(ImageIO, JpegHuffmanTablesOfMoreThan256CodesAreRefused) {
  // Found by fuzzing (tests/fuzz/regressions/image/stb_dht_more_than_256_codes.jpg): stb_image 2.27 builds a
  // Huffman table from its 16 code counts without checking that they sum to at most 256, and writes past its
  // 257-entry arrays. Such a table must be an InputError naming the file, before stb reads it.
  const std::string dir = tempDir();
  writeJPEG(dir + "/ok.jpg", randomImage(16, 12, 3, 6), 90);
  const std::string good = slurpBytes(dir + "/ok.jpg");
  const size_t dht = good.find("\xFF\xC4");
  ASSERT_NE(dht, std::string::npos);
  std::string bad = good;
  for (size_t i = 0; i < 16; ++i) bad[dht + 5 + i] = 0x20;  // after FF C4, length (2) and class/id (1): 512 codes
  const std::string path = dir + "/bad_dht.jpg";
  spit(path, bad);
  for (const std::string& e : {inputErrorOf([&] { readImageRGB8(path); }), inputErrorOf([&] { readImageInfo(path); })}) {
    EXPECT_NE(e.find(path), std::string::npos) << e;
    EXPECT_NE(e.find("Huffman table (DHT) at byte " + std::to_string(dht)), std::string::npos) << e;
    EXPECT_NE(e.find("= 512: must be at most 256"), std::string::npos) << e;
  }
  // The same check must not refuse the genuine file (its tables hold at most 256 codes each), and a table
  // that is only reached after the first scan (as in progressive JPEGs) is checked too.
  EXPECT_EQ(readImageRGB8(dir + "/ok.jpg").width(), 16);
  const size_t sos = good.find("\xFF\xDA");
  ASSERT_NE(sos, std::string::npos);
  std::string late = good;
  const std::string bogus_dht = std::string("\xFF\xC4\x00\x13\x00", 5) + std::string(16, '\x20');
  late.insert(late.size() - 2, bogus_dht);  // just before EOI, after the scan
  spit(dir + "/late_dht.jpg", late);
  EXPECT_NE(inputErrorOf([&] { readImageRGB8(dir + "/late_dht.jpg"); }).find("must be at most 256"), std::string::npos);
}
