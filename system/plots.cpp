#include "system/plots.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdio>

#include "core/error.h"

namespace geogs::system {
namespace {

// 5x7 glyphs, one byte per row, bit 4 = leftmost column.
struct Glyph {
  char c;
  uint8_t rows[7];
};
constexpr Glyph kFont[] = {
    {'0', {0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E}}, {'1', {0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E}},
    {'2', {0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F}}, {'3', {0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E}},
    {'4', {0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02}}, {'5', {0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E}},
    {'6', {0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E}}, {'7', {0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08}},
    {'8', {0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E}}, {'9', {0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C}},
    {'A', {0x0E, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11}}, {'B', {0x1E, 0x11, 0x11, 0x1E, 0x11, 0x11, 0x1E}},
    {'C', {0x0E, 0x11, 0x10, 0x10, 0x10, 0x11, 0x0E}}, {'D', {0x1C, 0x12, 0x11, 0x11, 0x11, 0x12, 0x1C}},
    {'E', {0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x1F}}, {'F', {0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x10}},
    {'G', {0x0E, 0x11, 0x10, 0x17, 0x11, 0x11, 0x0F}}, {'H', {0x11, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11}},
    {'I', {0x0E, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E}}, {'J', {0x07, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0C}},
    {'K', {0x11, 0x12, 0x14, 0x18, 0x14, 0x12, 0x11}}, {'L', {0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1F}},
    {'M', {0x11, 0x1B, 0x15, 0x15, 0x11, 0x11, 0x11}}, {'N', {0x11, 0x11, 0x19, 0x15, 0x13, 0x11, 0x11}},
    {'O', {0x0E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E}}, {'P', {0x1E, 0x11, 0x11, 0x1E, 0x10, 0x10, 0x10}},
    {'Q', {0x0E, 0x11, 0x11, 0x11, 0x15, 0x12, 0x0D}}, {'R', {0x1E, 0x11, 0x11, 0x1E, 0x14, 0x12, 0x11}},
    {'S', {0x0F, 0x10, 0x10, 0x0E, 0x01, 0x01, 0x1E}}, {'T', {0x1F, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04}},
    {'U', {0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E}}, {'V', {0x11, 0x11, 0x11, 0x11, 0x11, 0x0A, 0x04}},
    {'W', {0x11, 0x11, 0x11, 0x15, 0x15, 0x15, 0x0A}}, {'X', {0x11, 0x11, 0x0A, 0x04, 0x0A, 0x11, 0x11}},
    {'Y', {0x11, 0x11, 0x11, 0x0A, 0x04, 0x04, 0x04}}, {'Z', {0x1F, 0x01, 0x02, 0x04, 0x08, 0x10, 0x1F}},
    {'.', {0x00, 0x00, 0x00, 0x00, 0x00, 0x0C, 0x0C}}, {'-', {0x00, 0x00, 0x00, 0x1F, 0x00, 0x00, 0x00}},
    {':', {0x00, 0x0C, 0x0C, 0x00, 0x0C, 0x0C, 0x00}}, {'/', {0x01, 0x01, 0x02, 0x04, 0x08, 0x10, 0x10}},
    {'(', {0x02, 0x04, 0x08, 0x08, 0x08, 0x04, 0x02}}, {')', {0x08, 0x04, 0x02, 0x02, 0x02, 0x04, 0x08}},
    {'+', {0x00, 0x04, 0x04, 0x1F, 0x04, 0x04, 0x00}}, {'=', {0x00, 0x00, 0x1F, 0x00, 0x1F, 0x00, 0x00}},
    {'_', {0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x1F}}, {'%', {0x18, 0x19, 0x02, 0x04, 0x08, 0x13, 0x03}},
    {'|', {0x04, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04}}, {',', {0x00, 0x00, 0x00, 0x00, 0x0C, 0x04, 0x08}},
};

const Glyph* findGlyph(char c) {
  if (c >= 'a' && c <= 'z') c = static_cast<char>(c - 'a' + 'A');
  for (const Glyph& g : kFont)
    if (g.c == c) return &g;
  return nullptr;  // space and unknown characters draw nothing
}

// A "nice" tick step (1, 2 or 5 times a power of ten) giving about `target` ticks over `range`.
double niceStep(double range, int target) {
  if (!(range > 0)) return 1.0;
  const double raw = range / target;
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  const double f = raw / mag;
  const double nice = f < 1.5 ? 1 : (f < 3.5 ? 2 : (f < 7.5 ? 5 : 10));
  return nice * mag;
}

std::string formatTick(double v, double step) {
  char buf[32];
  const int decimals = step >= 1 ? 0 : static_cast<int>(std::ceil(-std::log10(step) - 1e-9));
  std::snprintf(buf, sizeof(buf), "%.*f", std::min(decimals, 6), std::fabs(v) < 1e-12 ? 0.0 : v);
  return buf;
}

constexpr Rgb kAxis = {40, 40, 40};
constexpr Rgb kGrid = {225, 225, 225};

}  // namespace

Canvas::Canvas(int width, int height, Rgb bg) : image_(width, height, 3) {
  if (width <= 0 || height <= 0)
    throwInputError("Canvas", "size", std::to_string(width) + "x" + std::to_string(height), "must be positive");
  fillRect(0, 0, width - 1, height - 1, bg);
}
Canvas::Canvas(ImageRGB8 image) : image_(std::move(image)) {
  if (image_.channels() != 3) throwInputError("Canvas", "channels", image_.channels(), "must be 3");
}

void Canvas::pixel(int x, int y, Rgb c) {
  if (x < 0 || y < 0 || x >= width() || y >= height()) return;
  for (int k = 0; k < 3; ++k) image_.at(x, y, k) = c[k];
}

void Canvas::fillRect(int x0, int y0, int x1, int y1, Rgb c) {
  if (x0 > x1) std::swap(x0, x1);
  if (y0 > y1) std::swap(y0, y1);
  x0 = std::max(x0, 0);
  y0 = std::max(y0, 0);
  x1 = std::min(x1, width() - 1);
  y1 = std::min(y1, height() - 1);
  for (int y = y0; y <= y1; ++y)
    for (int x = x0; x <= x1; ++x)
      for (int k = 0; k < 3; ++k) image_.at(x, y, k) = c[k];
}

void Canvas::line(int x0, int y0, int x1, int y1, Rgb c, int thickness) {
  const int lo = -(thickness - 1) / 2, hi = thickness / 2;
  const int dx = std::abs(x1 - x0), dy = -std::abs(y1 - y0);
  const int sx = x0 < x1 ? 1 : -1, sy = y0 < y1 ? 1 : -1;
  int err = dx + dy;
  // Long segments far outside the canvas are pointless to walk; clamp the walk length.
  for (int steps = 0; steps < 100000; ++steps) {
    if (thickness <= 1) pixel(x0, y0, c); else fillRect(x0 + lo, y0 + lo, x0 + hi, y0 + hi, c);
    if (x0 == x1 && y0 == y1) break;
    const int e2 = 2 * err;
    if (e2 >= dy) { err += dy; x0 += sx; }
    if (e2 <= dx) { err += dx; y0 += sy; }
  }
}

int Canvas::text(int x, int y, const std::string& s, Rgb c, int scale) {
  int cx = x;
  for (char ch : s) {
    if (const Glyph* g = findGlyph(ch)) {
      for (int r = 0; r < 7; ++r)
        for (int col = 0; col < 5; ++col)
          if (g->rows[r] & (0x10 >> col)) fillRect(cx + col * scale, y + r * scale, cx + (col + 1) * scale - 1, y + (r + 1) * scale - 1, c);
    }
    cx += 6 * scale;
  }
  return cx - x;
}

Rgb heatColor(double t) {
  if (!std::isfinite(t)) t = 0;
  t = std::min(1.0, std::max(0.0, t));
  // Piecewise-linear control points sampled from the inferno colour map.
  static constexpr double kStops[][4] = {{0.00, 0, 0, 4},       {0.25, 87, 16, 110},  {0.50, 188, 55, 84},
                                         {0.75, 249, 142, 9},  {1.00, 252, 255, 164}};
  for (int i = 0; i < 4; ++i) {
    if (t <= kStops[i + 1][0]) {
      const double f = (t - kStops[i][0]) / (kStops[i + 1][0] - kStops[i][0]);
      Rgb c;
      for (int k = 0; k < 3; ++k) c[k] = static_cast<uint8_t>(std::lround(kStops[i][k + 1] + f * (kStops[i + 1][k + 1] - kStops[i][k + 1])));
      return c;
    }
  }
  return {252, 255, 164};
}

ImageRGB8 linePlot(const std::vector<double>& x, const std::vector<double>& y, const LinePlotOptions& o) {
  if (x.size() != y.size()) throwInputError("linePlot", "x/y sizes", std::to_string(x.size()) + "/" + std::to_string(y.size()), "must be equal");
  Canvas cv(o.width, o.height);
  const int left = 70, right = 20, top = 34, bottom = 46;
  const int px0 = left, px1 = o.width - right, py0 = top, py1 = o.height - bottom;
  double xmin = 1e300, xmax = -1e300, ymin = 1e300, ymax = -1e300;
  for (size_t i = 0; i < x.size(); ++i) {
    if (!std::isfinite(x[i]) || !std::isfinite(y[i])) continue;
    xmin = std::min(xmin, x[i]); xmax = std::max(xmax, x[i]);
    ymin = std::min(ymin, y[i]); ymax = std::max(ymax, y[i]);
  }
  if (xmin > xmax) { xmin = 0; xmax = 1; ymin = 0; ymax = 1; }
  if (xmax - xmin < 1e-12) { xmin -= 0.5; xmax += 0.5; }
  if (ymax - ymin < 1e-12) { ymin -= 0.5; ymax += 0.5; }
  const double ystep = niceStep(ymax - ymin, 5), xstep = niceStep(xmax - xmin, 8);
  ymin = std::floor(ymin / ystep) * ystep;
  ymax = std::ceil(ymax / ystep) * ystep;
  auto X = [&](double v) { return px0 + static_cast<int>(std::lround((v - xmin) / (xmax - xmin) * (px1 - px0))); };
  auto Y = [&](double v) { return py1 - static_cast<int>(std::lround((v - ymin) / (ymax - ymin) * (py1 - py0))); };
  for (double v = ymin; v <= ymax + 1e-9 * ystep; v += ystep) {
    cv.line(px0, Y(v), px1, Y(v), kGrid);
    const std::string t = formatTick(v, ystep);
    cv.text(px0 - 6 - Canvas::textWidth(t), Y(v) - 3, t, kAxis);
  }
  for (double v = std::ceil(xmin / xstep) * xstep; v <= xmax + 1e-9 * xstep; v += xstep) {
    cv.line(X(v), py0, X(v), py1, kGrid);
    const std::string t = formatTick(v, xstep);
    cv.text(X(v) - Canvas::textWidth(t) / 2, py1 + 6, t, kAxis);
  }
  cv.line(px0, py1, px1, py1, kAxis);
  cv.line(px0, py0, px0, py1, kAxis);
  if (std::isfinite(o.reference_y)) {
    for (int xx = px0; xx < px1; xx += 8) cv.line(xx, Y(o.reference_y), std::min(xx + 4, px1), Y(o.reference_y), {214, 39, 40});
  }
  bool have_prev = false;
  int lx = 0, ly = 0;
  for (size_t i = 0; i < x.size(); ++i) {
    if (!std::isfinite(x[i]) || !std::isfinite(y[i])) { have_prev = false; continue; }
    const int cx = X(x[i]), cy = Y(y[i]);
    if (have_prev) cv.line(lx, ly, cx, cy, o.color, 2); else cv.fillRect(cx - 1, cy - 1, cx + 1, cy + 1, o.color);
    lx = cx; ly = cy; have_prev = true;
  }
  cv.text((o.width - Canvas::textWidth(o.title, 2)) / 2, 8, o.title, kAxis, 2);
  cv.text((px0 + px1 - Canvas::textWidth(o.x_label)) / 2, o.height - 16, o.x_label, kAxis);
  cv.text(4, py0 - 14, o.y_label, kAxis);
  return cv.release();
}

ImageRGB8 topDownPlot(const std::vector<Eigen::Vector3d>& estimated, const std::vector<Eigen::Vector3d>& reference,
                      const std::string& title, int size) {
  Canvas cv(size, size);
  const std::vector<Eigen::Vector3d>& basis_src = reference.size() >= 3 ? reference : estimated;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : basis_src) mean += p;
  if (!basis_src.empty()) mean /= static_cast<double>(basis_src.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& p : basis_src) cov += (p - mean) * (p - mean).transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
  // Eigenvalues ascend: columns 2 and 1 span the plane of largest spread.
  Eigen::Vector3d a1 = es.eigenvectors().col(2), a2 = es.eigenvectors().col(1);
  if (basis_src.size() < 3 || !a1.allFinite()) { a1 = Eigen::Vector3d::UnitX(); a2 = Eigen::Vector3d::UnitY(); }
  auto project = [&](const Eigen::Vector3d& p) { return Eigen::Vector2d((p - mean).dot(a1), (p - mean).dot(a2)); };
  double lo0 = 1e300, hi0 = -1e300, lo1 = 1e300, hi1 = -1e300;
  for (const auto* traj : {&estimated, &reference})
    for (const auto& p : *traj) {
      if (!p.allFinite()) continue;
      const Eigen::Vector2d q = project(p);
      lo0 = std::min(lo0, q.x()); hi0 = std::max(hi0, q.x());
      lo1 = std::min(lo1, q.y()); hi1 = std::max(hi1, q.y());
    }
  if (lo0 > hi0) { lo0 = lo1 = -1; hi0 = hi1 = 1; }
  const int margin = 50, top = 40;
  const double span = std::max({hi0 - lo0, hi1 - lo1, 1e-6});  // equal scale on both axes
  const double scale = (size - 2 * margin) / span;
  const double c0 = 0.5 * (lo0 + hi0), c1 = 0.5 * (lo1 + hi1);
  auto toPx = [&](const Eigen::Vector2d& q) {
    return std::pair<int, int>(static_cast<int>(std::lround(size / 2.0 + (q.x() - c0) * scale)),
                               static_cast<int>(std::lround((size + top) / 2.0 - (q.y() - c1) * scale)));
  };
  // Scale bar with a nice length.
  const double bar = niceStep(span, 4);
  const int bar_px = static_cast<int>(std::lround(bar * scale));
  cv.line(margin, size - 20, margin + bar_px, size - 20, kAxis, 2);
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%g M", bar);
  cv.text(margin + bar_px + 8, size - 23, buf, kAxis);
  auto draw = [&](const std::vector<Eigen::Vector3d>& traj, Rgb color) {
    bool have = false;
    std::pair<int, int> prev{0, 0};
    for (const auto& p : traj) {
      if (!p.allFinite()) { have = false; continue; }
      const auto q = toPx(project(p));
      if (have) cv.line(prev.first, prev.second, q.first, q.second, color, 2);
      prev = q;
      have = true;
    }
  };
  const Rgb kGt = {31, 119, 180}, kEst = {255, 127, 14};
  draw(reference, kGt);
  draw(estimated, kEst);
  cv.text((size - Canvas::textWidth(title, 2)) / 2, 8, title, kAxis, 2);
  cv.fillRect(size - 150, size - 40, size - 138, size - 34, kGt);
  cv.text(size - 132, size - 41, "GROUND TRUTH", kAxis);
  cv.fillRect(size - 150, size - 24, size - 138, size - 18, kEst);
  cv.text(size - 132, size - 25, "ESTIMATED", kAxis);
  return cv.release();
}

ImageRGB8 heatMap(const ImageF& values, double max_value) {
  if (values.channels() != 1) throwInputError("heatMap", "channels", values.channels(), "must be 1");
  if (!(std::isfinite(max_value) && max_value > 0)) throwInputError("heatMap", "max_value", max_value, "must be finite and > 0");
  ImageRGB8 out(values.width(), values.height(), 3);
  for (size_t i = 0; i < values.size(); ++i) {
    const Rgb c = heatColor(static_cast<double>(values.data()[i]) / max_value);
    for (int k = 0; k < 3; ++k) out.data()[i * 3 + k] = c[k];
  }
  return out;
}

ImageRGB8 hconcat(const std::vector<ImageRGB8>& images, int gap, Rgb gap_color) {
  int w = 0, h = 0;
  for (const auto& im : images) { w += im.width(); h = std::max(h, im.height()); }
  if (images.empty() || w == 0) throwInputError("hconcat", "images", images.size(), "must contain non-empty images");
  w += gap * static_cast<int>(images.size() - 1);
  ImageRGB8 out = Canvas(w, h, gap_color).release();
  int x0 = 0;
  for (const auto& im : images) {
    if (im.channels() != 3) throwInputError("hconcat", "channels", im.channels(), "must be 3");
    for (int y = 0; y < im.height(); ++y)
      for (int x = 0; x < im.width(); ++x)
        for (int k = 0; k < 3; ++k) out.at(x0 + x, y, k) = im.at(x, y, k);
    x0 += im.width() + gap;
  }
  return out;
}

ImageRGB8 vconcat(const std::vector<ImageRGB8>& images, int gap, Rgb gap_color) {
  int w = 0, h = 0;
  for (const auto& im : images) { h += im.height(); w = std::max(w, im.width()); }
  if (images.empty() || h == 0) throwInputError("vconcat", "images", images.size(), "must contain non-empty images");
  h += gap * static_cast<int>(images.size() - 1);
  ImageRGB8 out = Canvas(w, h, gap_color).release();
  int y0 = 0;
  for (const auto& im : images) {
    if (im.channels() != 3) throwInputError("vconcat", "channels", im.channels(), "must be 3");
    for (int y = 0; y < im.height(); ++y)
      for (int x = 0; x < im.width(); ++x)
        for (int k = 0; k < 3; ++k) out.at(x, y0 + y, k) = im.at(x, y, k);
    y0 += im.height() + gap;
  }
  return out;
}

}  // namespace geogs::system
