#include "orb_slam3/frame.h"

#include <cmath>
#include <opencv2/calib3d.hpp>

#include "core/error.h"
#include "orb_slam3/map.h"

namespace geogs::orb {

std::shared_ptr<FrameCalibration> FrameCalibration::create(const PinholeIntrinsics& camera, double bf,
                                                           double th_depth, const OrbExtractor& extractor) {
  auto c = std::make_shared<FrameCalibration>();
  c->camera = camera;
  c->bf = bf;
  c->th_depth = th_depth;
  c->scale_factors = extractor.scaleFactors();
  c->level_sigma2 = extractor.levelSigma2();
  c->inv_level_sigma2 = extractor.invLevelSigma2();
  c->n_levels = static_cast<int>(c->scale_factors.size());
  c->log_scale_factor = static_cast<float>(std::log(extractor.options().scale_factor));
  const float w = static_cast<float>(camera.width), h = static_cast<float>(camera.height);
  if (camera.hasDistortion()) {
    std::vector<cv::Point2f> corners = {{0, 0}, {w, 0}, {0, h}, {w, h}};
    auto un = c->undistort(corners);
    c->min_x = std::min(un[0].x, un[2].x);
    c->max_x = std::max(un[1].x, un[3].x);
    c->min_y = std::min(un[0].y, un[1].y);
    c->max_y = std::max(un[2].y, un[3].y);
  } else {
    c->min_x = 0;
    c->max_x = w;
    c->min_y = 0;
    c->max_y = h;
  }
  c->grid_inv_w = Features::kGridCols / (c->max_x - c->min_x);
  c->grid_inv_h = Features::kGridRows / (c->max_y - c->min_y);
  return c;
}

std::vector<cv::Point2f> FrameCalibration::undistort(const std::vector<cv::Point2f>& pts) const {
  if (!camera.hasDistortion() || pts.empty()) return pts;
  cv::Mat K = (cv::Mat_<double>(3, 3) << camera.fx, 0, camera.cx, 0, camera.fy, camera.cy, 0, 0, 1);
  cv::Mat D = (cv::Mat_<double>(1, 5) << camera.dist[0], camera.dist[1], camera.dist[2], camera.dist[3],
               camera.dist[4]);
  std::vector<cv::Point2f> out;
  // P = K maps the normalised undistorted points back to pixels of the same pinhole camera.
  cv::undistortPoints(pts, out, K, D, cv::noArray(), K);
  return out;
}

bool Features::posInGrid(const cv::KeyPoint& kp, int* gx, int* gy) const {
  *gx = static_cast<int>(std::lround((kp.pt.x - calib->min_x) * calib->grid_inv_w));
  *gy = static_cast<int>(std::lround((kp.pt.y - calib->min_y) * calib->grid_inv_h));
  return *gx >= 0 && *gx < kGridCols && *gy >= 0 && *gy < kGridRows;
}

std::vector<size_t> Features::featuresInArea(float x, float y, float r, int min_level, int max_level) const {
  std::vector<size_t> idx;
  featuresInArea(x, y, r, min_level, max_level, &idx);
  return idx;
}

void Features::featuresInArea(float x, float y, float r, int min_level, int max_level, std::vector<size_t>* out) const {
  std::vector<size_t>& idx = *out;
  idx.clear();
  const FrameCalibration& c = *calib;
  const int min_cx = std::max(0, static_cast<int>(std::floor((x - c.min_x - r) * c.grid_inv_w)));
  const int max_cx = std::min(kGridCols - 1, static_cast<int>(std::ceil((x - c.min_x + r) * c.grid_inv_w)));
  const int min_cy = std::max(0, static_cast<int>(std::floor((y - c.min_y - r) * c.grid_inv_h)));
  const int max_cy = std::min(kGridRows - 1, static_cast<int>(std::ceil((y - c.min_y + r) * c.grid_inv_h)));
  if (min_cx >= kGridCols || max_cx < 0 || min_cy >= kGridRows || max_cy < 0) return;
  const bool check_levels = (min_level > 0) || (max_level >= 0);
  for (int ix = min_cx; ix <= max_cx; ++ix)
    for (int iy = min_cy; iy <= max_cy; ++iy)
      for (uint32_t k = grid_start[static_cast<size_t>(ix * kGridRows + iy)],
                    end = grid_start[static_cast<size_t>(ix * kGridRows + iy + 1)];
           k < end; ++k) {
        const size_t i = grid_items[k];
        const cv::KeyPoint& kp = keys_un[i];
        if (check_levels) {
          if (kp.octave < min_level) continue;
          if (max_level >= 0 && kp.octave > max_level) continue;
        }
        if (std::fabs(kp.pt.x - x) < r && std::fabs(kp.pt.y - y) < r) idx.push_back(i);
      }
}

Eigen::Vector3d Features::unproject(size_t i) const {
  const double z = depth[i];
  const double x = (static_cast<double>(keys_un[i].pt.x) - calib->cx()) * z / calib->fx();
  const double y = (static_cast<double>(keys_un[i].pt.y) - calib->cy()) * z / calib->fy();
  return {x, y, z};
}

namespace {
std::shared_ptr<Features> buildFeatures(std::vector<cv::KeyPoint> keys, cv::Mat descriptors, std::vector<float> depth,
                                        std::shared_ptr<const FrameCalibration> calib, const CameraTwist* motion) {
  auto f = std::make_shared<Features>();
  f->calib = calib;
  f->keys = std::move(keys);
  f->descriptors = std::move(descriptors);
  const size_t n = f->keys.size();
  std::vector<cv::Point2f> pts(n);
  for (size_t i = 0; i < n; ++i) pts[i] = f->keys[i].pt;
  auto un = calib->undistort(pts);
  f->depth_measured = depth;
  if (motion && calib->readout_seconds > 0) {
    std::vector<float> rows(n);  // capture time follows the row as detected, on the distorted sensor image
    for (size_t i = 0; i < n; ++i) rows[i] = f->keys[i].pt.y;
    compensateRollingShutter(calib->camera, rows, calib->readout_seconds, *motion, &un, &depth);
  }
  f->keys_un = f->keys;
  for (size_t i = 0; i < n; ++i) f->keys_un[i].pt = un[i];
  f->depth = std::move(depth);
  f->u_right.assign(n, -1.0f);
  for (size_t i = 0; i < n; ++i) {
    if (f->depth[i] > 0 && std::isfinite(f->depth[i])) {
      f->u_right[i] = static_cast<float>(static_cast<double>(f->keys_un[i].pt.x) - calib->bf / static_cast<double>(f->depth[i]));
    } else {
      f->depth[i] = -1.0f;
    }
  }
  // Counting sort by cell: indices stay in increasing order within each cell.
  constexpr size_t kCells = static_cast<size_t>(Features::kGridCols) * Features::kGridRows;
  std::vector<int32_t> cell_of(n, -1);
  f->grid_start.assign(kCells + 1, 0);
  for (size_t i = 0; i < n; ++i) {
    int gx, gy;
    if (!f->posInGrid(f->keys_un[i], &gx, &gy)) continue;
    cell_of[i] = gx * Features::kGridRows + gy;
    ++f->grid_start[static_cast<size_t>(cell_of[i]) + 1];
  }
  for (size_t c = 0; c < kCells; ++c) f->grid_start[c + 1] += f->grid_start[c];
  f->grid_items.resize(f->grid_start[kCells]);
  std::vector<uint32_t> fill(f->grid_start.begin(), f->grid_start.end() - 1);
  for (size_t i = 0; i < n; ++i)
    if (cell_of[i] >= 0) f->grid_items[fill[static_cast<size_t>(cell_of[i])]++] = static_cast<uint32_t>(i);
  return f;
}
}  // namespace

Frame Frame::fromKeypoints(uint64_t frame_id, double ts, std::vector<cv::KeyPoint> keys, cv::Mat descriptors,
                           const std::vector<float>& depth, std::shared_ptr<const FrameCalibration> calib,
                           const CameraTwist* motion) {
  if (depth.size() != keys.size() || descriptors.rows != static_cast<int>(keys.size()))
    throwInputError("Frame::fromKeypoints", "depth.size() / descriptors.rows", depth.size(),
                    "must equal the number of keypoints (" + std::to_string(keys.size()) + ")");
  Frame fr;
  fr.id = frame_id;
  fr.timestamp = ts;
  fr.feat = buildFeatures(std::move(keys), std::move(descriptors), depth, std::move(calib), motion);
  fr.map_points.assign(fr.feat->size(), nullptr);
  fr.outlier.assign(fr.feat->size(), false);
  return fr;
}

Frame::Frame(uint64_t frame_id, double ts, std::vector<cv::KeyPoint> keys, cv::Mat desc, const cv::Mat& depth_m,
             std::shared_ptr<const FrameCalibration> calib, const CameraTwist* motion)
    : id(frame_id), timestamp(ts) {
  if (desc.rows != static_cast<int>(keys.size()))
    throwInputError("Frame", "descriptors.rows", desc.rows,
                    "must equal the number of keypoints (" + std::to_string(keys.size()) + ")");
  // Depth is registered to the (distorted) colour image, so it is read at the detected position.
  std::vector<float> depth(keys.size(), -1.0f);
  for (size_t i = 0; i < keys.size(); ++i) {
    const int x = static_cast<int>(std::lround(keys[i].pt.x)), y = static_cast<int>(std::lround(keys[i].pt.y));
    if (x < 0 || y < 0 || x >= depth_m.cols || y >= depth_m.rows) continue;
    const float d = depth_m.at<float>(y, x);
    if (d > 0 && std::isfinite(d)) depth[i] = d;
  }
  feat = buildFeatures(std::move(keys), std::move(desc), std::move(depth), std::move(calib), motion);
  map_points.assign(feat->size(), nullptr);
  outlier.assign(feat->size(), false);
}

void Frame::compensateRollingShutter(const CameraTwist& motion) {
  if (!feat || feat->calib->readout_seconds <= 0) return;
  feat = buildFeatures(feat->keys, feat->descriptors, feat->depth_measured, feat->calib, &motion);
}

bool Frame::isInFrustum(MapPoint* mp, float view_cos_limit) const {
  mp->track_in_view = false;
  const Eigen::Vector3d P = mp->pos();
  const Eigen::Vector3d Pc = T_cam_world * P;
  if (Pc.z() < 0) return false;
  const FrameCalibration& c = *feat->calib;
  const double inv_z = 1.0 / Pc.z();
  const double u = c.fx() * Pc.x() * inv_z + c.cx(), v = c.fy() * Pc.y() * inv_z + c.cy();
  if (u < static_cast<double>(c.min_x) || u > static_cast<double>(c.max_x) || v < static_cast<double>(c.min_y) || v > static_cast<double>(c.max_y)) return false;
  const Eigen::Vector3d PO = P - cameraCenter();
  const double dist = PO.norm();
  if (dist < static_cast<double>(mp->minDistance()) || dist > static_cast<double>(mp->maxDistance())) return false;
  const double view_cos = PO.dot(mp->normal()) / dist;
  if (view_cos < static_cast<double>(view_cos_limit)) return false;
  mp->track_in_view = true;
  mp->track_proj_x = static_cast<float>(u);
  mp->track_proj_y = static_cast<float>(v);
  mp->track_proj_xr = static_cast<float>(u - c.bf * inv_z);
  mp->track_scale_level = mp->predictScale(static_cast<float>(dist), c);
  mp->track_view_cos = static_cast<float>(view_cos);
  return true;
}

}  // namespace geogs::orb
