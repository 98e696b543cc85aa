// Camera-control and overlay math of the viewer (GL-free), against closed forms: the pinhole projection,
// rigid-motion identities and the geometry of the near-plane clip.
#include <gtest/gtest.h>

#include <cmath>

#include "viewer/camera_control.h"
#include "viewer/overlay_geometry.h"
#include "tests/support/intrinsics.h"

using namespace geogs;
using namespace geogs::viewer;

namespace {

PinholeIntrinsics kinect() {
  PinholeIntrinsics k = geogs::test::pinhole(640, 480, 525, 520, 319.5, 239.5);
  return k;
}

Eigen::Vector2d pix(const Eigen::Isometry3d& T_world_cam, const Eigen::Vector3d& p_world, const PinholeIntrinsics& k) {
  const Eigen::Vector3d p = T_world_cam.inverse() * p_world;
  return {k.fx * p.x() / p.z() + k.cx, k.fy * p.y() / p.z() + k.cy};
}

void expectRotation(const Eigen::Isometry3d& T) {
  EXPECT_NEAR((T.linear() * T.linear().transpose() - Eigen::Matrix3d::Identity()).norm(), 0, 1e-12);
  EXPECT_NEAR(T.linear().determinant(), 1, 1e-12);
}

}  // namespace

TEST(ViewerCamera, LookAtPutsTargetAtPrincipalPointAndUpUpwards) {
  const Eigen::Vector3d eye(1, -2, 0.5), target(-0.3, 0.4, 3), up(0.1, -1, 0.2);
  const Eigen::Isometry3d T = lookAt(eye, target, up);
  expectRotation(T);
  const PinholeIntrinsics k = kinect();
  EXPECT_NEAR((pix(T, target, k) - Eigen::Vector2d(k.cx, k.cy)).norm(), 0, 1e-9);
  // A point displaced along up from the target appears above it (smaller v) and not to the side.
  const Eigen::Vector3d z = T.linear().col(2);
  const Eigen::Vector3d up_in_image_plane = (up - up.dot(z) * z).normalized();
  const Eigen::Vector3d above = target + 0.1 * up_in_image_plane;
  EXPECT_LT(pix(T, above, k).y(), k.cy);
  EXPECT_NEAR(pix(T, above, k).x(), k.cx, 1e-9);
  EXPECT_THROW(lookAt(eye, eye, up), std::invalid_argument);
  EXPECT_THROW(lookAt(eye, eye + up, up), std::invalid_argument);
}

TEST(ViewerCamera, OrbitReproducesALevelPoseAndKeepsTheTarget) {
  // A level camera (its x axis normal to up) 2 m from the point it looks at.
  const Eigen::Vector3d up(0, -1, 0);
  const Eigen::Isometry3d start = lookAt(Eigen::Vector3d(0.5, -1, -2), Eigen::Vector3d(0.2, 0, 0), up);
  const double d = (Eigen::Vector3d(0.5, -1, -2) - Eigen::Vector3d(0.2, 0, 0)).norm();
  OrbitCamera orbit(start, d, up);
  EXPECT_NEAR((orbit.pose().matrix() - start.matrix()).norm(), 0, 1e-9);
  EXPECT_NEAR((orbit.target - Eigen::Vector3d(0.2, 0, 0)).norm(), 0, 1e-9);
  const PinholeIntrinsics k = kinect();
  // Any rotation keeps the camera at the same distance, looking at the target.
  orbit.rotate(130, -40, k.fy);
  EXPECT_NEAR((orbit.pose().translation() - orbit.target).norm(), d, 1e-9);
  EXPECT_NEAR((pix(orbit.pose(), orbit.target, k) - Eigen::Vector2d(k.cx, k.cy)).norm(), 0, 1e-9);
  // Yaw by 2 pi (a drag of 2 pi focal lengths) comes back to the same pose.
  const Eigen::Isometry3d before = orbit.pose();
  orbit.rotate(2 * M_PI * k.fy, 0, k.fy);
  EXPECT_NEAR((orbit.pose().matrix() - before.matrix()).norm(), 0, 1e-9);
  // Pitch is clamped short of the pole, where up would stop being defined.
  orbit.rotate(0, 1e6, k.fy);
  EXPECT_NEAR(orbit.pitch, OrbitCamera::kMaxPitch, 1e-12);
  expectRotation(orbit.pose());
}

TEST(ViewerCamera, OrbitPanMovesAPointAtTargetDepthWithTheCursor) {
  const Eigen::Vector3d up(0, -1, 0);
  OrbitCamera orbit(lookAt(Eigen::Vector3d(0, -1, -3), Eigen::Vector3d(0, 0, 0), up), std::sqrt(10.0), up);
  orbit.rotate(50, 20, 500);
  const PinholeIntrinsics k = kinect();
  // A point in the target's depth plane, off-centre.
  const Eigen::Isometry3d T0 = orbit.pose();
  const Eigen::Vector3d p = orbit.target + 0.3 * T0.linear().col(0) - 0.2 * T0.linear().col(1);
  const Eigen::Vector2d before = pix(T0, p, k);
  orbit.pan(37, -12, k.fy);
  const Eigen::Vector2d after = pix(orbit.pose(), p, k);
  // Translation parallel to the image plane by t shifts a point at depth z by f t / z (fy here; x by fx/fy).
  EXPECT_NEAR(after.y() - before.y(), -12, 1e-9);
  EXPECT_NEAR(after.x() - before.x(), 37 * k.fx / k.fy, 1e-9);
}

TEST(ViewerCamera, OrbitZoomScalesDistanceAndKeepsTheView) {
  const Eigen::Vector3d up(0, 0, 1);
  OrbitCamera orbit(lookAt(Eigen::Vector3d(3, 0, 1), Eigen::Vector3d(0, 0, 0), up), std::sqrt(10.0), up);
  const Eigen::Matrix3d R = orbit.pose().linear();
  orbit.zoom(2);
  EXPECT_NEAR(orbit.distance, std::sqrt(10.0) * 0.81, 1e-12);
  EXPECT_NEAR((orbit.pose().linear() - R).norm(), 0, 1e-12);
  orbit.zoom(-1e4);
  EXPECT_EQ(orbit.distance, 1e4);
}

TEST(ViewerCamera, FlyLookAndMove) {
  const Eigen::Vector3d up(0, -1, 0);
  const Eigen::Isometry3d start = lookAt(Eigen::Vector3d(1, -0.5, 0), Eigen::Vector3d(1, -0.5, 1), up);
  FlyCamera fly(start, up);
  EXPECT_NEAR((fly.pose().matrix() - start.matrix()).norm(), 0, 1e-12);
  // Moving keeps the orientation and goes along the camera's own axes.
  fly.move({0.2, -0.1, 0.5});
  EXPECT_NEAR((fly.pose().linear() - start.linear()).norm(), 0, 1e-12);
  EXPECT_NEAR((fly.position - (start * Eigen::Vector3d(0.2, -0.1, 0.5))).norm(), 0, 1e-12);
  // A drag to the right turns right: a point straight ahead then appears left of centre, by f tan(angle).
  const PinholeIntrinsics k = kinect();
  const Eigen::Vector3d ahead = fly.pose() * Eigen::Vector3d(0, 0, 4);
  fly.look(0.1 * k.fy, 0, k.fy);
  EXPECT_NEAR(pix(fly.pose(), ahead, k).x() - k.cx, -k.fx * std::tan(0.1), 1e-9);
  EXPECT_NEAR(pix(fly.pose(), ahead, k).y() - k.cy, 0, 1e-9);
  // Dragging down looks down: the same point moves up in the image.
  fly.look(0, 0.05 * k.fy, k.fy);
  EXPECT_LT(pix(fly.pose(), ahead, k).y(), k.cy);
}

TEST(ViewerCamera, FollowSitsBehindAndAboveTheTrackedCamera) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(0.7, Eigen::Vector3d(0.2, 1, 0.1).normalized()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(1, 2, 3);
  FollowCamera follow;
  const Eigen::Isometry3d V = follow.pose(T);
  expectRotation(V);
  // In the tracked camera's frame the view sits at (0, -height, -back) and looks at (0, 0, ahead).
  const Eigen::Vector3d eye_in_tracked = T.inverse() * V.translation();
  EXPECT_NEAR((eye_in_tracked - Eigen::Vector3d(0, -follow.height, -follow.back)).norm(), 0, 1e-12);
  const PinholeIntrinsics k = kinect();
  EXPECT_NEAR((pix(V, T * Eigen::Vector3d(0, 0, follow.ahead), k) - Eigen::Vector2d(k.cx, k.cy)).norm(), 0, 1e-9);
  // The tracked camera itself is in view, below the centre (the view is above it).
  const Eigen::Vector2d c = pix(V, T.translation(), k);
  EXPECT_GT(c.y(), k.cy);
  EXPECT_NEAR(c.x(), k.cx, 1e-9);
}

TEST(ViewerCamera, PaneIntrinsics) {
  const PinholeIntrinsics k = kinect();
  const PinholeIntrinsics same = paneIntrinsics(k, 640, 480);
  EXPECT_EQ(same.fx, k.fx);
  EXPECT_EQ(same.cx, k.cx);
  EXPECT_EQ(same.cy, k.cy);
  const PinholeIntrinsics big = paneIntrinsics(k, 900, 720);
  // Same vertical field of view: the top edge's ray angle is unchanged.
  EXPECT_NEAR(std::atan2(0.5 * 720, big.fy), std::atan2(0.5 * 480, k.fy), 1e-12);
  EXPECT_NEAR(big.fx / big.fy, k.fx / k.fy, 1e-12);
  EXPECT_EQ(big.cx, 449.5);
}

TEST(ViewerOverlay, SegmentClippedExactlyAtTheNearPlane) {
  const PinholeIntrinsics k = kinect();
  const Eigen::Isometry3d T_cam_world = Eigen::Isometry3d::Identity();
  // Both in front: plain projection.
  auto s = projectSegment({0.1, 0.2, 1}, {-0.3, 0.1, 2}, T_cam_world, k, 0.05);
  ASSERT_TRUE(s);
  EXPECT_NEAR((s->a - Eigen::Vector2d(k.fx * 0.1 + k.cx, k.fy * 0.2 + k.cy)).norm(), 0, 1e-9);
  EXPECT_NEAR((s->b - Eigen::Vector2d(k.fx * -0.15 + k.cx, k.fy * 0.05 + k.cy)).norm(), 0, 1e-9);
  // One end behind: the clipped end is the segment's point at z = near.
  const Eigen::Vector3d a(0.2, 0.1, 1.0), b(-0.4, 0.3, -1.0);
  s = projectSegment(a, b, T_cam_world, k, 0.1);
  ASSERT_TRUE(s);
  const double t = (0.1 - 1.0) / (-1.0 - 1.0);
  const Eigen::Vector3d on = a + t * (b - a);
  EXPECT_NEAR((s->b - Eigen::Vector2d(k.fx * on.x() / 0.1 + k.cx, k.fy * on.y() / 0.1 + k.cy)).norm(), 0, 1e-9);
  EXPECT_NEAR((s->a - Eigen::Vector2d(k.fx * 0.2 + k.cx, k.fy * 0.1 + k.cy)).norm(), 0, 1e-9);
  // Both behind: nothing.
  EXPECT_FALSE(projectSegment({0, 0, -1}, {1, 0, 0.05}, T_cam_world, k, 0.1));
  EXPECT_FALSE(projectPoint({0, 0, 0.01}, T_cam_world, k, 0.1));
}

TEST(ViewerOverlay, FrustumCornersProjectToTheImageCorners) {
  const PinholeIntrinsics k = kinect();
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitY()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(0.3, -0.2, 1);
  const Frustum f = cameraFrustum(T, k, 0.25);
  EXPECT_NEAR((f.points[0] - T.translation()).norm(), 0, 1e-12);
  const Eigen::Vector2d corners[4] = {{-0.5, -0.5}, {639.5, -0.5}, {639.5, 479.5}, {-0.5, 479.5}};
  for (int i = 0; i < 4; ++i) {
    EXPECT_NEAR((T.inverse() * f.points[i + 1]).z(), 0.25, 1e-12);
    EXPECT_NEAR((pix(T, f.points[i + 1], k) - corners[i]).norm(), 0, 1e-9);
  }
  // Polyline: consecutive segments, the invisible ones dropped.
  const std::vector<Eigen::Vector3d> line = {{0, 0, 1}, {0.1, 0, 1}, {0.1, 0, -1}, {0.2, 0, -2}};
  EXPECT_EQ(projectPolyline(line, Eigen::Isometry3d::Identity(), k, 0.1).size(), 2u);
}
