#include "orb_slam3/orb_extractor.h"

#include <algorithm>
#include <cmath>
#include <list>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"

namespace geogs::orb {
namespace {
// ORB's patch is 31 x 31 (radius 15); ORB-SLAM keeps keypoints 19 px from each level's border so that
// the rotated BRIEF pattern (which reaches ~sqrt(2)*15 px) stays inside the image.
constexpr int kPatchSize = 31;
constexpr int kHalfPatch = 15;
constexpr int kEdgeThreshold = 19;
}  // namespace

void OrbExtractorOptions::Check() const {
  GEOGS_CHECK_OPTION("OrbExtractorOptions", *this, n_features, n_features >= 10, ">= 10");
  GEOGS_CHECK_OPTION("OrbExtractorOptions", *this, scale_factor, scale_factor > 1.0 && scale_factor <= 2.0,
                     "in (1, 2]");
  GEOGS_CHECK_OPTION("OrbExtractorOptions", *this, n_levels, n_levels >= 1 && n_levels <= 16, "in [1, 16]");
  GEOGS_CHECK_OPTION("OrbExtractorOptions", *this, ini_th_fast, ini_th_fast >= 1 && ini_th_fast <= 255,
                     "in [1, 255]");
  GEOGS_CHECK_OPTION("OrbExtractorOptions", *this, min_th_fast, min_th_fast >= 1 && min_th_fast <= ini_th_fast,
                     "in [1, ini_th_fast]");
  GEOGS_CHECK_OPTION("OrbExtractorOptions", *this, cell_size, cell_size >= 10 && cell_size <= 200, "in [10, 200]");
}

OrbExtractor::OrbExtractor(const OrbExtractorOptions& options) : options_(options) {
  options_.Check();
  const int L = options_.n_levels;
  scale_factors_.resize(L);
  level_sigma2_.resize(L);
  inv_level_sigma2_.resize(L);
  scale_factors_[0] = 1.0f;
  for (int i = 1; i < L; ++i) scale_factors_[i] = scale_factors_[i - 1] * static_cast<float>(options_.scale_factor);
  for (int i = 0; i < L; ++i) {
    level_sigma2_[i] = scale_factors_[i] * scale_factors_[i];
    inv_level_sigma2_[i] = 1.0f / level_sigma2_[i];
  }
  // Geometric series: N0 (1 + q + ... + q^(L-1)) = N with q = 1/s, so N0 = N (1 - q) / (1 - q^L).
  const double q = 1.0 / options_.scale_factor;
  double n_per_level = options_.n_features * (1 - q) / (1 - std::pow(q, L));
  features_per_level_.resize(L);
  int sum = 0;
  for (int i = 0; i < L - 1; ++i) {
    features_per_level_[i] = static_cast<int>(std::lround(n_per_level));
    sum += features_per_level_[i];
    n_per_level *= q;
  }
  features_per_level_[L - 1] = std::max(options_.n_features - sum, 0);

  // Circular patch: umax[v] = half-width of row v of a disc of radius 15, made symmetric as in ORB.
  umax_.resize(kHalfPatch + 1);
  const int vmax = static_cast<int>(std::floor(kHalfPatch * std::sqrt(2.0) / 2 + 1));
  const int vmin = static_cast<int>(std::ceil(kHalfPatch * std::sqrt(2.0) / 2));
  const double hp2 = kHalfPatch * kHalfPatch;
  for (int v = 0; v <= vmax; ++v) umax_[v] = static_cast<int>(std::lround(std::sqrt(hp2 - v * v)));
  for (int v = kHalfPatch, v0 = 0; v >= vmin; --v) {
    while (umax_[v0] == umax_[v0 + 1]) ++v0;
    umax_[v] = v0;
    ++v0;
  }
  // One ORB object per concurrent descriptor call (OpenCV does not promise that one object may compute from
  // several threads at once).
  for (auto& d : descriptors_)
    d = cv::ORB::create(options_.n_features, static_cast<float>(options_.scale_factor), L, kEdgeThreshold, 0, 2,
                        cv::ORB::HARRIS_SCORE, kPatchSize, options_.ini_th_fast);
}

std::vector<cv::Mat> OrbExtractor::buildPyramid(const cv::Mat& gray) const {
  std::vector<cv::Mat> pyr(options_.n_levels);
  pyr[0] = gray;
  for (int i = 1; i < options_.n_levels; ++i) {
    const float inv = 1.0f / scale_factors_[i];
    cv::Size sz(static_cast<int>(std::lround(gray.cols * inv)), static_cast<int>(std::lround(gray.rows * inv)));
    cv::resize(pyr[i - 1], pyr[i], sz, 0, 0, cv::INTER_LINEAR);
  }
  return pyr;
}

float OrbExtractor::intensityCentroidAngle(const cv::Mat& img, cv::Point2f pt) const {
  // Rosin's intensity centroid: theta = atan2(m01, m10), m_pq = sum x^p y^q I(x, y) over the disc.
  const int cx = static_cast<int>(std::lround(pt.x)), cy = static_cast<int>(std::lround(pt.y));
  int m01 = 0, m10 = 0;
  const uchar* center = img.ptr<uchar>(cy) + cx;
  for (int u = -kHalfPatch; u <= kHalfPatch; ++u) m10 += u * center[u];
  const int step = static_cast<int>(img.step1());
  for (int v = 1; v <= kHalfPatch; ++v) {
    int v_sum = 0;
    const int d = umax_[v];
    for (int u = -d; u <= d; ++u) {
      const int val_plus = center[u + v * step], val_minus = center[u - v * step];
      v_sum += (val_plus - val_minus);
      m10 += u * (val_plus + val_minus);
    }
    m01 += v * v_sum;
  }
  float deg = static_cast<float>(std::atan2(static_cast<double>(m01), static_cast<double>(m10)) * 180.0 / CV_PI);
  if (deg < 0) deg += 360.0f;
  return deg;
}

namespace {
struct QuadNode {
  std::vector<cv::KeyPoint> kps;
  cv::Point2i ul, ur, bl, br;
  bool no_more = false;
  void divide(QuadNode& n1, QuadNode& n2, QuadNode& n3, QuadNode& n4) const {
    const int hx = static_cast<int>(std::ceil(static_cast<float>(ur.x - ul.x) / 2));
    const int hy = static_cast<int>(std::ceil(static_cast<float>(br.y - ul.y) / 2));
    n1.ul = ul; n1.ur = {ul.x + hx, ul.y}; n1.bl = {ul.x, ul.y + hy}; n1.br = {ul.x + hx, ul.y + hy};
    n2.ul = n1.ur; n2.ur = ur; n2.bl = n1.br; n2.br = {ur.x, ul.y + hy};
    n3.ul = n1.bl; n3.ur = n1.br; n3.bl = bl; n3.br = {n1.br.x, bl.y};
    n4.ul = n3.ur; n4.ur = n2.br; n4.bl = n3.br; n4.br = br;
    for (const auto& kp : kps) {
      if (kp.pt.x < n1.ur.x) {
        (kp.pt.y < n1.br.y ? n1 : n3).kps.push_back(kp);
      } else {
        (kp.pt.y < n1.br.y ? n2 : n4).kps.push_back(kp);
      }
    }
    for (QuadNode* n : {&n1, &n2, &n3, &n4}) n->no_more = n->kps.size() == 1;
  }
};
}  // namespace

std::vector<cv::KeyPoint> OrbExtractor::distributeQuadtree(const std::vector<cv::KeyPoint>& candidates, int min_x,
                                                           int max_x, int min_y, int max_y, int n) {
  if (candidates.empty() || n <= 0) return {};
  // Initial nodes: as many square-ish columns as the aspect ratio (1 for 640 x 480).
  const int n_ini = std::max(1, static_cast<int>(std::lround(static_cast<float>(max_x - min_x) / (max_y - min_y))));
  const float hx = static_cast<float>(max_x - min_x) / n_ini;
  std::list<QuadNode> nodes;
  std::vector<QuadNode*> ini(n_ini);
  for (int i = 0; i < n_ini; ++i) {
    QuadNode nd;
    nd.ul = {static_cast<int>(hx * i), 0};
    nd.ur = {static_cast<int>(hx * (i + 1)), 0};
    nd.bl = {nd.ul.x, max_y - min_y};
    nd.br = {nd.ur.x, max_y - min_y};
    nodes.push_back(nd);
    ini[i] = &nodes.back();
  }
  for (const auto& kp : candidates) {
    int idx = std::min(n_ini - 1, std::max(0, static_cast<int>(kp.pt.x / hx)));
    ini[idx]->kps.push_back(kp);
  }
  for (auto it = nodes.begin(); it != nodes.end();) {
    if (it->kps.size() == 1) {
      it->no_more = true;
      ++it;
    } else if (it->kps.empty()) {
      it = nodes.erase(it);
    } else {
      ++it;
    }
  }
  bool finish = false;
  while (!finish) {
    const size_t prev = nodes.size();
    std::vector<std::pair<size_t, QuadNode*>> expandable;  // (size, node) of nodes just created
    int to_expand = 0;
    for (auto it = nodes.begin(); it != nodes.end();) {
      if (it->no_more) {
        ++it;
        continue;
      }
      QuadNode c[4];
      it->divide(c[0], c[1], c[2], c[3]);
      for (auto& ch : c) {
        if (ch.kps.empty()) continue;
        nodes.push_front(std::move(ch));
        if (nodes.front().kps.size() > 1) {
          ++to_expand;
          expandable.emplace_back(nodes.front().kps.size(), &nodes.front());
        }
      }
      it = nodes.erase(it);
    }
    if (static_cast<int>(nodes.size()) >= n || nodes.size() == prev) {
      finish = true;
    } else if (static_cast<int>(nodes.size()) + to_expand * 3 > n) {
      // Close to the target: split only the most populated nodes, one at a time, until n is reached.
      while (!finish) {
        const size_t prev2 = nodes.size();
        auto prev_expandable = expandable;
        expandable.clear();
        std::stable_sort(prev_expandable.begin(), prev_expandable.end(),
                         [](const auto& a, const auto& b) { return a.first > b.first; });
        for (auto& pe : prev_expandable) {
          QuadNode* node = pe.second;
          QuadNode c[4];
          node->divide(c[0], c[1], c[2], c[3]);
          for (auto& ch : c) {
            if (ch.kps.empty()) continue;
            nodes.push_front(std::move(ch));
            if (nodes.front().kps.size() > 1) expandable.emplace_back(nodes.front().kps.size(), &nodes.front());
          }
          for (auto it = nodes.begin(); it != nodes.end(); ++it)
            if (&*it == node) {
              nodes.erase(it);
              break;
            }
          if (static_cast<int>(nodes.size()) >= n) break;
        }
        if (static_cast<int>(nodes.size()) >= n || nodes.size() == prev2) finish = true;
      }
    }
  }
  std::vector<cv::KeyPoint> out;
  out.reserve(nodes.size());
  for (const auto& nd : nodes) {
    const cv::KeyPoint* best = &nd.kps[0];
    for (const auto& kp : nd.kps)
      if (kp.response > best->response) best = &kp;
    out.push_back(*best);
  }
  (void)min_y;
  return out;
}

OrbExtractor::CellGrid OrbExtractor::cellGrid(const cv::Mat& img) const {
  const int W = options_.cell_size;
  CellGrid g;
  // FAST needs a 3 px ring, hence the border is EDGE_THRESHOLD - 3 and cells overlap by 6 px.
  g.min_x = kEdgeThreshold - 3;
  g.min_y = g.min_x;
  g.max_x = img.cols - kEdgeThreshold + 3;
  g.max_y = img.rows - kEdgeThreshold + 3;
  if (g.max_x - g.min_x < 16 || g.max_y - g.min_y < 16) return g;  // n_rows = 0: nothing to detect
  const float width = static_cast<float>(g.max_x - g.min_x), height = static_cast<float>(g.max_y - g.min_y);
  g.n_cols = std::max(1, static_cast<int>(width / W));
  g.n_rows = std::max(1, static_cast<int>(height / W));
  g.w_cell = static_cast<int>(std::ceil(width / g.n_cols));
  g.h_cell = static_cast<int>(std::ceil(height / g.n_rows));
  return g;
}

void OrbExtractor::fastCellRow(const cv::Mat& img, const CellGrid& g, int i, std::vector<cv::KeyPoint>* out) const {
  const int ini_y = g.min_y + i * g.h_cell;
  if (ini_y >= g.max_y - 3) return;
  const int end_y = std::min(ini_y + g.h_cell + 6, g.max_y);
  for (int j = 0; j < g.n_cols; ++j) {
    const int ini_x = g.min_x + j * g.w_cell;
    if (ini_x >= g.max_x - 6) continue;
    const int end_x = std::min(ini_x + g.w_cell + 6, g.max_x);
    cv::Mat cell = img.rowRange(ini_y, end_y).colRange(ini_x, end_x);
    std::vector<cv::KeyPoint> kps;
    cv::FAST(cell, kps, options_.ini_th_fast, true);
    if (kps.empty()) cv::FAST(cell, kps, options_.min_th_fast, true);
    for (auto& kp : kps) {
      // Coordinates relative to (min_x, min_y), as the quadtree expects.
      kp.pt.x += static_cast<float>(j * g.w_cell);
      kp.pt.y += static_cast<float>(i * g.h_cell);
      out->push_back(kp);
    }
  }
}

std::vector<cv::KeyPoint> OrbExtractor::keepAndOrient(const cv::Mat& img, const CellGrid& g,
                                                      const std::vector<cv::KeyPoint>& candidates, int level) const {
  std::vector<cv::KeyPoint> kept =
      distributeQuadtree(candidates, g.min_x, g.max_x, g.min_y, g.max_y, features_per_level_[level]);
  const float scale = scale_factors_[level];
  for (auto& kp : kept) {
    kp.pt.x += static_cast<float>(g.min_x);
    kp.pt.y += static_cast<float>(g.min_y);
    kp.octave = level;
    kp.size = kPatchSize * scale;
    kp.angle = intensityCentroidAngle(img, kp.pt);
    kp.pt *= scale;  // OpenCV ORB's convention (it samples the level at pt / scale)
  }
  return kept;
}

void OrbExtractor::extract(const cv::Mat& gray, std::vector<cv::KeyPoint>* keypoints, cv::Mat* descriptors) const {
  if (gray.empty() || gray.type() != CV_8UC1)
    throwInputError("OrbExtractor::extract", "image", gray.type(), "must be a non-empty CV_8UC1 image");
  const std::vector<cv::Mat> pyr = buildPyramid(gray);
  // FAST runs on every row of cells of every level as one task each (level 0 alone is a quarter of the
  // pixels, so splitting by level only was bounded by it); then each level's quadtree and orientation.
  // Every task writes its own vector and they are joined in (level, row) order, the serial order, so
  // the result does not depend on the thread count.
  const size_t L = static_cast<size_t>(options_.n_levels);
  std::vector<CellGrid> grids(L);
  std::vector<size_t> first_task(L + 1, 0);
  for (size_t l = 0; l < L; ++l) {
    grids[l] = cellGrid(pyr[l]);
    first_task[l + 1] = first_task[l] + static_cast<size_t>(grids[l].n_rows);
  }
  std::vector<std::vector<cv::KeyPoint>> per_row(first_task[L]);
  cv::parallel_for_(cv::Range(0, static_cast<int>(first_task[L])), [&](const cv::Range& r) {
    for (int t = r.start; t < r.end; ++t) {
      const size_t l = static_cast<size_t>(std::upper_bound(first_task.begin(), first_task.end(), t) -
                                           first_task.begin()) - 1;
      fastCellRow(pyr[l], grids[l], t - static_cast<int>(first_task[l]), &per_row[static_cast<size_t>(t)]);
    }
  });
  std::vector<std::vector<cv::KeyPoint>> per_level(L);
  cv::parallel_for_(cv::Range(0, options_.n_levels), [&](const cv::Range& r) {
    for (int level = r.start; level < r.end; ++level) {
      const size_t l = static_cast<size_t>(level);
      if (grids[l].n_rows == 0) continue;
      std::vector<cv::KeyPoint> candidates;
      for (size_t t = first_task[l]; t < first_task[l + 1]; ++t)
        candidates.insert(candidates.end(), per_row[t].begin(), per_row[t].end());
      per_level[l] = keepAndOrient(pyr[l], grids[l], candidates, level);
    }
  });
  std::vector<cv::KeyPoint> all;
  all.reserve(options_.n_features * 2);
  for (const auto& level_kps : per_level) all.insert(all.end(), level_kps.begin(), level_kps.end());
  // Descriptors: OpenCV's steered BRIEF (learned 256-pair pattern, 7x7 Gaussian blur per level) on our
  // keypoints. It may drop keypoints too close to the border, so keep the correspondence via class_id.
  for (size_t i = 0; i < all.size(); ++i) all[i].class_id = static_cast<int>(i);
  // OpenCV computes each descriptor from the keypoint and its level's blurred image alone, so on a many-core
  // machine the keypoints go to a few concurrent calls (each blurs its own pyramid, a fixed ~1.5 ms that is
  // not worth paying twice on few cores) and their rows are joined in order: the same rows as one call.
  const int n_chunks = std::clamp(cv::getNumThreads() / 4, 1, static_cast<int>(descriptors_.size()));
  std::vector<cv::KeyPoint> kps;
  cv::Mat desc;
  if (n_chunks == 1 || all.size() < 64) {
    kps = all;
    descriptors_[0]->compute(gray, kps, desc);
  } else {
    std::vector<std::vector<cv::KeyPoint>> chunk_kps(static_cast<size_t>(n_chunks));
    std::vector<cv::Mat> chunk_desc(static_cast<size_t>(n_chunks));
    const size_t per_chunk = (all.size() + static_cast<size_t>(n_chunks) - 1) / static_cast<size_t>(n_chunks);
    cv::parallel_for_(cv::Range(0, n_chunks), [&](const cv::Range& r) {
      for (int c = r.start; c < r.end; ++c) {
        const size_t b = std::min(all.size(), static_cast<size_t>(c) * per_chunk);
        const size_t e = std::min(all.size(), b + per_chunk);
        auto& ck = chunk_kps[static_cast<size_t>(c)];
        ck.assign(all.begin() + static_cast<std::ptrdiff_t>(b), all.begin() + static_cast<std::ptrdiff_t>(e));
        if (!ck.empty()) descriptors_[static_cast<size_t>(c)]->compute(gray, ck, chunk_desc[static_cast<size_t>(c)]);
      }
    });
    std::vector<cv::Mat> rows;
    for (size_t c = 0; c < chunk_kps.size(); ++c) {
      kps.insert(kps.end(), chunk_kps[c].begin(), chunk_kps[c].end());
      if (!chunk_desc[c].empty()) rows.push_back(chunk_desc[c]);
    }
    if (!rows.empty()) cv::vconcat(rows, desc);
  }
  keypoints->clear();
  keypoints->reserve(kps.size());
  *descriptors = cv::Mat(static_cast<int>(kps.size()), 32, CV_8U);
  for (size_t i = 0; i < kps.size(); ++i) {
    cv::KeyPoint kp = all[static_cast<size_t>(kps[i].class_id)];  // our angle/octave, in case OpenCV changed them
    kp.class_id = -1;
    // Level-0 position of the level pixel centre: cv::resize aligns pixel centres, so level pixel x_l
    // covers level-0 pixels around (x_l + 0.5) s - 0.5, not x_l s (ORB-SLAM's convention).
    // The chained resizes use the ratios of the rounded level sizes, so the exact level-0 scale of
    // level l is W / W_l (e.g. 640 / 179 = 3.575 instead of 1.2^7 = 3.583: 1.3 px at the border).
    const float s = scale_factors_[kp.octave];
    const cv::Mat& lvl = pyr[static_cast<size_t>(kp.octave)];
    const float sx = static_cast<float>(gray.cols) / static_cast<float>(lvl.cols);
    const float sy = static_cast<float>(gray.rows) / static_cast<float>(lvl.rows);
    kp.pt.x = (kp.pt.x / s + 0.5f) * sx - 0.5f;
    kp.pt.y = (kp.pt.y / s + 0.5f) * sy - 0.5f;
    keypoints->push_back(kp);
    desc.row(static_cast<int>(i)).copyTo(descriptors->row(static_cast<int>(i)));
  }
}

}  // namespace geogs::orb
