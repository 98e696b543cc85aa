// Tracking on real Kinect frames (Microsoft 7-Scenes redkitchen, ../shared/data; skips when absent), against the
// dataset's KinectFusion ground truth: a covered lens loses tracking, and relocalisation must bring the camera
// back into the SAME map frame (not a new one) when the real frames resume.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>

#include "core/trajectory_eval.h"
#include "datasets/sequence.h"
#include "orb_slam3/tracker.h"

namespace geogs::orb {
namespace {

namespace fs = std::filesystem;

struct RealRun {
  std::vector<bool> ok;     ///< per frame: tracked
  Trajectory est;           ///< tracked frames, T_world_cam as track() returned it
  std::vector<size_t> idx;  ///< frame index of each est entry
  TrackerStats stats;
};

// Frames [0, end) of the sequence through a deterministic tracker; frames [blank_from, blank_to) replaced by a
// covered lens (uniform grey, no depth).
RealRun runSevenScenes(const Sequence& seq, size_t end, size_t blank_from, size_t blank_to) {
  const std::string camera_file = std::string(GEOGS_SOURCE_DIR) + "/cfg/orb_slam3/sevenscenes.yaml";
  CameraFileOptions settings = loadCameraFile(camera_file);
  settings.camera.width = seq.intrinsics().width;
  settings.camera.height = seq.intrinsics().height;
  TrackerOptions opt;
  opt.deterministic = true;  // the same trajectory on every machine
  Tracker tracker(settings, opt, nullptr);
  RealRun run;
  for (size_t i = 0; i < end; ++i) {
    geogs::Frame f = seq.frame(i);
    if (i >= blank_from && i < blank_to) {
      f.rgb = ImageRGB8(f.rgb.width(), f.rgb.height(), 3, 128);
      f.depth = ImageF(f.depth.width(), f.depth.height(), 1, 0.0f);
    }
    const TrackResult r = tracker.track(f.rgb, f.depth, f.timestamp);
    // A rolling-shutter camera file (sevenscenes.yaml has a readout): the first frame waits for the second
    // (NotInitialized), which gives the motion during it; it is not a loss.
    run.ok.push_back(r.state == TrackingState::Ok || (i == 0 && r.state == TrackingState::NotInitialized));
    if (r.state == TrackingState::Ok) {
      run.est.push_back({f.timestamp, r.T_cam_world.inverse()});
      run.idx.push_back(i);
    }
  }
  tracker.shutdown();
  run.stats = tracker.stats();
  return run;
}

// RMSE of the frames [from, to) of `run` under the rigid alignment fitted to its frames [0, fit_to) alone.
double errorUnderEarlyAlignment(const Trajectory& gt, const RealRun& run, size_t fit_to, size_t from, size_t to) {
  Trajectory early, late;
  for (size_t k = 0; k < run.est.size(); ++k) {
    if (run.idx[k] < fit_to) early.push_back(run.est[k]);
    if (run.idx[k] >= from && run.idx[k] < to) late.push_back(run.est[k]);
  }
  const Alignment a = evaluateTrajectory(gt, early).alignment;
  const TrajectoryEvalResult late_eval = evaluateTrajectory(gt, late);
  double sq = 0;
  for (const auto& [gi, ei] : late_eval.matches)
    sq += (a.apply(late[ei].T_world_cam.translation()) - gt[gi].T_world_cam.translation()).squaredNorm();
  return std::sqrt(sq / static_cast<double>(late_eval.matches.size()));
}

TEST(TrackerRealData, SevenScenesCoveredLensIsRelocalisedInTheSameMapFrame) {
  const fs::path dir = fs::path(GEOGS_SHARED_DATA) / "7scenes-redkitchen-0000-0399";
  if (!fs::exists(dir / "frame-000229.pose.txt")) GTEST_SKIP() << "no 7-Scenes frames at " << dir;
  SequenceOptions so;
  so.camera_file = std::string(GEOGS_SOURCE_DIR) + "/cfg/orb_slam3/sevenscenes.yaml";
  auto seq = openSequence("sevenscenes", dir.string(), so);
  // Frames 150..179 are a covered lens: from frame 149 to 180 the camera moves 0.13 m and turns 20 deg (GT).
  constexpr size_t kBlankFrom = 150, kBlankTo = 180, kEnd = 230;
  Trajectory gt;
  for (size_t i = 0; i < kEnd; ++i) gt.push_back({seq->record(i).timestamp, *seq->record(i).T_world_cam});
  const RealRun covered = runSevenScenes(*seq, kEnd, kBlankFrom, kBlankTo);
  const RealRun reference = runSevenScenes(*seq, kEnd, kEnd, kEnd);  // the same frames, never covered

  size_t lost_before = 0, tracked_in_blank = 0, first_back = 0, lost_after = 0;
  for (size_t i = 0; i < kEnd; ++i) {
    if (i < kBlankFrom) lost_before += !covered.ok[i];
    else if (i < kBlankTo) tracked_in_blank += covered.ok[i];
    else if (covered.ok[i] && !first_back) first_back = i;
    else if (!covered.ok[i] && first_back) ++lost_after;
  }
  EXPECT_EQ(lost_before, 0u);
  EXPECT_EQ(tracked_in_blank, 0u);  // nothing to track on a grey frame: no false relocalisation
  // Measured at be8fea8: back at frame 180, the first real frame.
  ASSERT_GT(first_back, 0u) << "never relocalised";
  EXPECT_LE(first_back, kBlankTo + 5);
  EXPECT_EQ(lost_after, 0u);
  EXPECT_EQ(covered.stats.relocalisations, 1u);
  EXPECT_EQ(covered.stats.map_resets, 0u);
  EXPECT_EQ(reference.stats.relocalisations, 0u);

  // Relocalised into the OLD map frame: the alignment fitted to the frames before the loss must fit the frames
  // after it about as well as it fits the same frames of the run that never lost them (that error is the map's
  // drift, extrapolated). A new map would start at the identity where the old one put frame 0: frame 180 is
  // 0.77 m from frame 0 (GT).
  const double e_covered = errorUnderEarlyAlignment(gt, covered, kBlankFrom, kBlankTo, kEnd);
  const double e_reference = errorUnderEarlyAlignment(gt, reference, kBlankFrom, kBlankTo, kEnd);
  const double ate_covered = evaluateTrajectory(gt, covered.est).ate.rmse;
  std::printf("frames %zu-%zu under the alignment of frames 0-%zu: %.2f cm after relocalisation at frame %zu, "
              "%.2f cm in the run without the loss; ATE of the whole covered run %.2f cm\n",
              kBlankTo, kEnd - 1, kBlankFrom - 1, 100 * e_covered, first_back, 100 * e_reference, 100 * ate_covered);
  // Measured at be8fea8: 6.85 cm after relocalisation vs 6.26 cm without the loss; whole covered run 2.46 cm.
  EXPECT_LT(e_covered, e_reference + 0.02);
  EXPECT_LT(ate_covered, 0.04);
}

}  // namespace
}  // namespace geogs::orb
