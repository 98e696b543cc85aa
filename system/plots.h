// Plots for the evaluation outputs people look at, drawn directly into RGB images and
// written with core/image_io's PNG writer: no plotting library is part of the dependency set.
#pragma once

#include <cstddef>  // size_t for core/image.h

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "core/image.h"

namespace geogs::system {

using Rgb = std::array<uint8_t, 3>;

/// A drawing surface over an ImageRGB8 (clips everything to the image).
class Canvas {
 public:
  Canvas(int width, int height, Rgb background = {255, 255, 255});
  explicit Canvas(ImageRGB8 image);
  int width() const { return image_.width(); }
  int height() const { return image_.height(); }
  const ImageRGB8& image() const { return image_; }
  ImageRGB8 release() { return std::move(image_); }

  void pixel(int x, int y, Rgb c);
  void fillRect(int x0, int y0, int x1, int y1, Rgb c);  ///< inclusive corners
  /// Line of `thickness` pixels (square brush) from (x0,y0) to (x1,y1), Bresenham's algorithm.
  void line(int x0, int y0, int x1, int y1, Rgb c, int thickness = 1);
  /// Text in a built-in 5x7 pixel font (digits, A-Z, a few symbols; lower case drawn as upper
  /// case) scaled by `scale`; (x, y) is the top-left corner. Returns the advance in pixels.
  int text(int x, int y, const std::string& s, Rgb c, int scale = 1);
  static int textWidth(const std::string& s, int scale = 1) { return static_cast<int>(s.size()) * 6 * scale; }
  static int textHeight(int scale = 1) { return 7 * scale; }

 private:
  ImageRGB8 image_;
};

/// Perceptually ordered colour map for heat maps (black -> purple -> red -> yellow -> white, the
/// shape of matplotlib's "inferno"), t clamped to [0, 1].
Rgb heatColor(double t);

/// A single-series line plot with axes, ticks and labels. Non-finite y values are skipped (gaps).
struct LinePlotOptions {
  int width = 900, height = 360;
  std::string title, x_label, y_label;
  Rgb color = {31, 119, 180};
  /// Horizontal reference line (e.g. the mean), drawn dashed if finite.
  double reference_y = std::numeric_limits<double>::quiet_NaN();
};
ImageRGB8 linePlot(const std::vector<double>& x, const std::vector<double>& y, const LinePlotOptions& options);

/// Top-down view of two trajectories (positions in the world frame). The view plane is spanned by
/// the two principal axes (largest variance) of the reference trajectory, which for hand-held or
/// robot motion is the ground plane: "top-down" without knowing each dataset's up axis. Equal
/// scale on both axes. `estimated` is drawn in orange, `reference` (ground truth) in blue.
ImageRGB8 topDownPlot(const std::vector<Eigen::Vector3d>& estimated, const std::vector<Eigen::Vector3d>& reference,
                      const std::string& title, int size = 640);

/// Residual heat map of a 1-channel image: value / max_value through heatColor.
ImageRGB8 heatMap(const ImageF& values, double max_value);

/// Side by side, top-aligned, separated by `gap` pixels of `gap_color`.
ImageRGB8 hconcat(const std::vector<ImageRGB8>& images, int gap = 4, Rgb gap_color = {255, 255, 255});
/// Stacked vertically, left-aligned.
ImageRGB8 vconcat(const std::vector<ImageRGB8>& images, int gap = 4, Rgb gap_color = {255, 255, 255});

}  // namespace geogs::system
