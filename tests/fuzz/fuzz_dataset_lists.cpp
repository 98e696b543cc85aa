// Fuzz target: the list, trajectory and intrinsics files of the three dataset layouts, read through
// openSequence (datasets/sequence.cpp) exactly as the programs open a sequence. Each process builds three
// small valid sequences (TUM, Replica, 7-Scenes; two 8x6 frames each) once; the first input byte picks
// which of their text files the rest of the input replaces:
//   0 TUM rgb.txt   1 TUM depth.txt   2 TUM groundtruth.txt   3 TUM associations file (--association)
//   4 Replica traj.txt   5 7-Scenes frame-000000.pose.txt   6 7-Scenes camera-intrinsics.txt
// The file is put back afterwards, so every input runs against the same fixture.
// An accepted sequence must have frames in increasing time, valid intrinsics and rigid poses, and its
// first frame must load at the camera's size.
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <memory>
#include <string>

#include "core/error.h"
#include "core/image_io.h"
#include "core/text_parse.h"
#include "datasets/sequence.h"
#include "tests/fuzz/fuzz_util.h"

namespace {

namespace fs = std::filesystem;
using namespace geogs;

constexpr int kW = 8, kH = 6;

struct Slot {
  DatasetFormat format;
  std::string dir;   // sequence directory
  std::string file;  // the file the input replaces
  std::string original;
  bool association = false;
};

void writeText(const std::string& path, const std::string& text) {
  fuzz::writeBytes(path, reinterpret_cast<const uint8_t*>(text.data()), text.size());
}

void writeFrameImages(const std::string& rgb, const std::string& depth, bool jpeg) {
  Image<uint8_t> c(kW, kH, 3);
  for (size_t i = 0; i < c.size(); ++i) c.data()[i] = static_cast<uint8_t>(i * 7);
  if (jpeg) {
    writeJPEG(rgb, c, 90);
  } else {
    writePNG(rgb, c);
  }
  ImageU16 d(kW, kH, 1);
  for (size_t i = 0; i < d.size(); ++i) d.data()[i] = static_cast<uint16_t>(1000 + i);
  writePNG16(depth, d);
}

const std::string kIdentityRow = "1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1\n";

std::vector<Slot> buildFixture() {
  const std::string root = fuzz::scratchPath("datasets");
  fs::remove_all(root);
  const std::string tum = root + "/tum", replica = root + "/replica", seven = root + "/seven";
  for (const std::string& d : {tum + "/rgb", tum + "/depth", replica + "/results", seven}) fs::create_directories(d);
  for (int i = 0; i < 2; ++i) {
    const std::string n = std::to_string(i);
    writeFrameImages(tum + "/rgb/" + n + ".png", tum + "/depth/" + n + ".png", false);
    writeFrameImages(replica + "/results/frame00000" + n + ".jpg", replica + "/results/depth00000" + n + ".png", true);
    writeFrameImages(seven + "/frame-00000" + n + ".color.png", seven + "/frame-00000" + n + ".depth.png", false);
    writeText(seven + "/frame-00000" + n + ".pose.txt", "1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n");
  }
  writeText(tum + "/rgb.txt", "# timestamp filename\n1.00 rgb/0.png\n1.10 rgb/1.png\n");
  writeText(tum + "/depth.txt", "# timestamp filename\n1.01 depth/0.png\n1.11 depth/1.png\n");
  writeText(tum + "/groundtruth.txt", "0.9 0 0 0 0 0 0 1\n1.05 0.1 0 0 0 0 0 1\n1.2 0.2 0 0 0 0 0 1\n");
  writeText(tum + "/assoc.txt", "1.00 rgb/0.png 1.01 depth/0.png\n1.10 rgb/1.png 1.11 depth/1.png\n");
  writeText(replica + "/traj.txt", kIdentityRow + kIdentityRow);
  writeText(seven + "/camera-intrinsics.txt", "585 0 4\n0 585 3\n0 0 1\n");
  std::vector<Slot> slots = {
      {DatasetFormat::kTum, tum, tum + "/rgb.txt", "", false},
      {DatasetFormat::kTum, tum, tum + "/depth.txt", "", false},
      {DatasetFormat::kTum, tum, tum + "/groundtruth.txt", "", false},
      {DatasetFormat::kTum, tum, tum + "/assoc.txt", "", true},
      {DatasetFormat::kReplica, replica, replica + "/traj.txt", "", false},
      {DatasetFormat::kSevenScenes, seven, seven + "/frame-000000.pose.txt", "", false},
      {DatasetFormat::kSevenScenes, seven, seven + "/camera-intrinsics.txt", "", false},
  };
  for (Slot& s : slots) {
    std::ifstream in(s.file, std::ios::binary);
    s.original.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  std::atexit([] { fs::remove_all(fuzz::scratchPath("datasets")); });
  return slots;
}

bool isRigid(const Eigen::Isometry3d& T) {
  const Eigen::Matrix3d R = T.linear();
  return T.matrix().allFinite() && (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() < 1e-6 &&
         R.determinant() > 0;
}

void checkAccepted(const Sequence& seq) {
  if (seq.size() == 0) fuzz::fuzzFail("openSequence returned an empty sequence");
  for (size_t i = 1; i < seq.size(); ++i)
    if (!(seq.record(i).timestamp > seq.record(i - 1).timestamp))
      fuzz::fuzzFail("frame timestamps do not increase at frame " + std::to_string(i));
  for (const FrameRecord& r : seq.records())
    if (!std::isfinite(r.timestamp) || (r.T_world_cam && !isRigid(*r.T_world_cam)))
      fuzz::fuzzFail("a frame has a non-finite timestamp or a non-rigid ground-truth pose");
  try {
    seq.intrinsics().check("fuzz: accepted intrinsics");
  } catch (const InputError& e) {
    fuzz::fuzzFail(std::string("accepted sequence has invalid intrinsics: ") + e.what());
  }
  // Frames load lazily, by design: a list may name, say, an 8-bit PNG as depth, which only frame(i) finds
  // (the run then stops there with an InputError). A frame that loads must have the camera's size.
  try {
    const Frame f = seq.frame(0);
    if (f.rgb.width() != seq.intrinsics().width || f.rgb.height() != seq.intrinsics().height ||
        f.depth.width() != f.rgb.width() || f.depth.height() != f.rgb.height())
      fuzz::fuzzFail("frame 0 loaded at a size other than the camera's");
  } catch (const InputError&) {
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static std::vector<Slot> slots = buildFixture();
  if (size == 0) return 0;
  Slot& slot = slots[data[0] % slots.size()];
  fuzz::writeBytes(slot.file, data + 1, size - 1);
  SequenceOptions options;
  if (slot.association) options.association_file = "assoc.txt";
  std::unique_ptr<Sequence> seq;
  try {
    seq = openSequence(slot.format, slot.dir, options);
  } catch (const InputError&) {
  }
  if (seq) checkAccepted(*seq);
  writeText(slot.file, slot.original);
  return 0;
}
