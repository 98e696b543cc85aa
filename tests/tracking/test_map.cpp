// Covisibility graph bookkeeping of orb_slam3/map.h under removal (map, covisibility graph,
// spanning tree). Reference: the graph built by hand in each test.
#include <gtest/gtest.h>

#include <set>

#include "orb_slam3/map.h"
#include "orb_slam3/orb_extractor.h"
#include "synthetic_room.h"

namespace geogs::orb {
namespace {

struct SmallMap {
  Map map;
  std::vector<KeyFrame*> kfs;
  explicit SmallMap(int n) {
    OrbExtractor ex{OrbExtractorOptions{}};
    auto calib = FrameCalibration::create(test::testIntrinsics(), 40, 3.2, ex);
    for (int i = 0; i < n; ++i)
      kfs.push_back(map.createKeyFrame(Frame::fromKeypoints(i, i, {}, cv::Mat(0, 32, CV_8U), {}, calib)));
  }
};

// Keyframe culling walks a keyframe's covisibles and removes some of them; each removal erases the edge from
// that same keyframe. Every covisible keyframe must be visited once, whatever is removed on the way.
TEST(MapCovisibility, RemovingCovisiblesWhileWalkingThemVisitsEachOnce) {
  SmallMap m(6);
  KeyFrame* kf = m.kfs[0];
  kf->is_origin = true;  // kfs[0] stays; the five others are linked to it with weights 50, 40, ..., 10
  for (int i = 1; i < 6; ++i) {
    kf->addConnection(m.kfs[i], 60 - 10 * i);
    m.kfs[i]->addConnection(kf, 60 - 10 * i);
  }
  ASSERT_EQ(kf->orderedCovisibles().size(), 5u);
  std::vector<uint64_t> visited;
  for (KeyFrame* k : kf->orderedCovisibles()) {
    EXPECT_FALSE(k->isBad()) << "keyframe " << k->id << " visited twice";
    visited.push_back(k->id);
    k->setBadFlag(&m.map);
  }
  EXPECT_EQ(visited, (std::vector<uint64_t>{1, 2, 3, 4, 5}));  // by decreasing weight
  for (int i = 1; i < 6; ++i) EXPECT_TRUE(m.kfs[i]->isBad()) << "keyframe " << i << " not removed";
  EXPECT_TRUE(kf->orderedCovisibles().empty());
  EXPECT_EQ(m.map.numKeyFrames(), 1u);
}

}  // namespace
}  // namespace geogs::orb
