// ORB extraction as ORB-SLAM3 does it (Mur-Artal & Tardos): an image pyramid (nLevels, scaleFactor),
// features per level in geometric proportion, FAST with iniThFAST on ~35 px cells and a fallback to
// minThFAST where a cell is empty, a quadtree to spread the keypoints evenly, intensity-centroid
// orientation (Rosin) and steered BRIEF descriptors (computed by OpenCV's ORB on our keypoints).
#pragma once

#include <array>
#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>
#include <vector>

namespace geogs::orb {

struct OrbExtractorOptions {
  int n_features = 1000;      ///< total keypoints over all levels (ORBextractor.nFeatures)
  double scale_factor = 1.2;  ///< pyramid scale between consecutive levels
  int n_levels = 8;           ///< pyramid levels
  int ini_th_fast = 20;       ///< FAST threshold tried first in each cell
  int min_th_fast = 7;        ///< fallback threshold for cells where iniThFAST finds nothing
  int cell_size = 35;         ///< FAST grid cell side in pixels (ORB-SLAM's W = 35)
  /// Throws InputError naming the field, its value and the rule.
  void Check() const;
};

class OrbExtractor {
 public:
  explicit OrbExtractor(const OrbExtractorOptions& options);

  /// Extracts keypoints (level-0 pixel coordinates, octave = level, angle in degrees, size = 31 * scale)
  /// and their 32-byte descriptors (rows of `descriptors`, CV_8U) from a CV_8UC1 image.
  void extract(const cv::Mat& gray, std::vector<cv::KeyPoint>* keypoints, cv::Mat* descriptors) const;

  const std::vector<float>& scaleFactors() const { return scale_factors_; }
  const std::vector<float>& levelSigma2() const { return level_sigma2_; }
  const std::vector<float>& invLevelSigma2() const { return inv_level_sigma2_; }
  /// Keypoints requested at each level: N0 * (1/s)^i, summing to n_features.
  const std::vector<int>& featuresPerLevel() const { return features_per_level_; }
  const OrbExtractorOptions& options() const { return options_; }

  /// Builds the pyramid (level i is level i-1 resized by 1/scaleFactor).
  std::vector<cv::Mat> buildPyramid(const cv::Mat& gray) const;
  /// Distributes `candidates` (level coordinates inside [min_x,max_x)x[min_y,max_y)) over a quadtree,
  /// keeping the strongest per leaf, until about `n` leaves exist (ORB-SLAM's DistributeOctTree).
  static std::vector<cv::KeyPoint> distributeQuadtree(const std::vector<cv::KeyPoint>& candidates, int min_x,
                                                      int max_x, int min_y, int max_y, int n);
  /// Intensity-centroid angle (degrees) of the circular patch of radius 15 around `pt`.
  float intensityCentroidAngle(const cv::Mat& level_image, cv::Point2f pt) const;

 private:
  /// The FAST cells of one level: [min_x, max_x) x [min_y, max_y) split into n_rows x n_cols cells of
  /// w_cell x h_cell px (plus 6 px overlap); n_rows = 0 where the level is too small to detect on.
  struct CellGrid {
    int min_x = 0, max_x = 0, min_y = 0, max_y = 0;
    int n_rows = 0, n_cols = 0, w_cell = 0, h_cell = 0;
  };
  CellGrid cellGrid(const cv::Mat& level_image) const;
  /// FAST (iniThFAST, else minThFAST) on the cells of row `row`, appended to `out` in cell order, in
  /// coordinates relative to (min_x, min_y).
  void fastCellRow(const cv::Mat& level_image, const CellGrid& grid, int row, std::vector<cv::KeyPoint>* out) const;
  /// The quadtree and the orientation on one level: its kept keypoints with octave, size and angle set, in
  /// level-0-scaled coordinates (pt * scale, OpenCV ORB's convention).
  std::vector<cv::KeyPoint> keepAndOrient(const cv::Mat& level_image, const CellGrid& grid,
                                          const std::vector<cv::KeyPoint>& candidates, int level) const;
  OrbExtractorOptions options_;
  std::vector<float> scale_factors_, level_sigma2_, inv_level_sigma2_;
  std::vector<int> features_per_level_;
  std::vector<int> umax_;  ///< half-width of the circular patch per row
  std::array<cv::Ptr<cv::ORB>, 4> descriptors_;  ///< steered BRIEF, one per concurrent descriptor call
};

}  // namespace geogs::orb
