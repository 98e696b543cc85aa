#include "datasets/synthetic_scene.h"

#include <algorithm>
#include <cmath>
#include <random>

#include "core/error.h"

namespace geogs {

void RoomOptions::Check() const {
  for (int i = 0; i < 3; ++i)
    if (!(std::isfinite(size[i]) && size[i] >= 2.0 && size[i] <= 50.0))
      throwInputError("RoomOptions", "size[" + std::to_string(i) + "]", size[i],
                      "must be in [2, 50] m (furniture needs 1 m along the walls; 50 m exceeds 16-bit depth)");
  GEOGS_CHECK_OPTION("RoomOptions", *this, boxes, boxes >= 0 && boxes <= 200, "in [0, 200]");
  GEOGS_CHECK_OPTION("RoomOptions", *this, posters, posters >= 0 && posters <= 100, "in [0, 100]");
  GEOGS_CHECK_OPTION("RoomOptions", *this, spheres, spheres >= 0 && spheres <= 100, "in [0, 100]");
  GEOGS_CHECK_OPTION("RoomOptions", *this, ambient, std::isfinite(ambient) && ambient >= 0 && ambient <= 1,
                     "in [0, 1]");
}

namespace {

// ---------------------------------------------------------------------------------------------
// Noise and filtered patterns
// ---------------------------------------------------------------------------------------------

// 32-bit integer hash (MurmurHash3 finaliser) of lattice coordinates and a seed.
inline uint32_t hashU32(uint32_t h) {
  h ^= h >> 16;
  h *= 0x85EBCA6Bu;
  h ^= h >> 13;
  h *= 0xC2B2AE35u;
  h ^= h >> 16;
  return h;
}
inline uint32_t hash3(int x, int y, int z, uint32_t seed) {
  // Large odd multipliers decorrelate the axes; one finaliser round mixes all bits.
  return hashU32(seed * 0x9E3779B1u + static_cast<uint32_t>(x) * 0x27D4EB2Fu + static_cast<uint32_t>(y) * 0x165667B1u +
                 static_cast<uint32_t>(z) * 0xD3A2646Cu);
}
inline double hashUnit(uint32_t h) { return static_cast<double>(h >> 8) * (1.0 / 16777216.0); }  // [0,1)

inline double fade(double t) { return t * t * t * (t * (t * 6 - 15) + 10); }  // C2 quintic

// Value noise in [0, 1]: trilinear interpolation (quintic weights) of lattice hashes.
double valueNoise(const Eigen::Vector3d& p, uint32_t seed) {
  const double fx = std::floor(p.x()), fy = std::floor(p.y()), fz = std::floor(p.z());
  const int ix = static_cast<int>(fx), iy = static_cast<int>(fy), iz = static_cast<int>(fz);
  const double ux = fade(p.x() - fx), uy = fade(p.y() - fy), uz = fade(p.z() - fz);
  double c[8];
  for (int k = 0; k < 8; ++k) c[k] = hashUnit(hash3(ix + (k & 1), iy + ((k >> 1) & 1), iz + (k >> 2), seed));
  auto lerp = [](double a, double b, double t) { return a + (b - a) * t; };
  const double x00 = lerp(c[0], c[1], ux), x10 = lerp(c[2], c[3], ux);
  const double x01 = lerp(c[4], c[5], ux), x11 = lerp(c[6], c[7], ux);
  return lerp(lerp(x00, x10, uy), lerp(x01, x11, uy), uz);
}

// Band-limited fBm in about [-0.5, 0.5]: octave k has frequency f0 * 2^k (cycles/m) and weight
// 0.5^k. An octave is faded out as its frequency approaches the pixel Nyquist limit: full weight
// while f * footprint < 0.25, none from 0.5 (the sampling limit of one sample per footprint).
double fbm(const Eigen::Vector3d& p, double f0, int octaves, double footprint, uint32_t seed) {
  double sum = 0, wsum = 0, f = f0, w = 1.0;
  for (int k = 0; k < octaves; ++k) {
    const double fadew = std::clamp(2.0 - 4.0 * f * footprint, 0.0, 1.0);
    if (fadew <= 0) break;
    sum += w * fadew * (valueNoise(p * f, seed + 1013u * static_cast<uint32_t>(k)) - 0.5);
    wsum += w;
    f *= 2.0;
    w *= 0.5;
  }
  return wsum > 0 ? sum / wsum * 1.6 : 0.0;  // 1.6: restore ~[-0.5,0.5] range
}

// Square wave s(x) = -1 on [2n, 2n+1), +1 on [2n+1, 2n+2), box-filtered over width w (in x units):
// the antiderivative of s is the triangle wave T(x) = 2|fract(x/2) - 1/2|, so the filtered value
// is (T(x + w/2) - T(x - w/2)) / w.
inline double triWave(double x) { return 2.0 * std::abs(x * 0.5 - std::floor(x * 0.5) - 0.5); }
inline double filteredSquare(double x, double w) {
  w = std::max(w, 1e-4);
  return (triWave(x + 0.5 * w) - triWave(x - 0.5 * w)) / w;
}
// Filtered checkerboard in [0, 1] with unit cells; w = filter width in cell units.
inline double filteredChecker(double u, double v, double w) {
  return 0.5 - 0.5 * filteredSquare(u, w) * filteredSquare(v, w);
}
// Pulse train: 1 on [n, n + g), 0 elsewhere, box-filtered over width w. Antiderivative
// P(x) = floor(x) g + min(fract(x), g).
inline double pulseIntegral(double x, double g) {
  const double fl = std::floor(x);
  return fl * g + std::min(x - fl, g);
}
inline double filteredPulse(double x, double g, double w) {
  w = std::max(w, 1e-4);
  return (pulseIntegral(x + 0.5 * w, g) - pulseIntegral(x - 0.5 * w, g)) / w;
}
// Antialiased step: 0 below edge, 1 above, over a footprint-wide ramp.
inline double aaStep(double edge, double x, double w) { return std::clamp((x - edge) / std::max(w, 1e-6) + 0.5, 0.0, 1.0); }

inline Eigen::Vector3f mix(const Eigen::Vector3f& a, const Eigen::Vector3f& b, double t) {
  const float u = static_cast<float>(std::clamp(t, 0.0, 1.0));
  return a + (b - a) * u;
}

Eigen::Vector3f hsv(float h, float s, float v) {
  const float hh = (h - std::floor(h)) * 6.0f;
  const int i = static_cast<int>(hh) % 6;
  const float f = hh - static_cast<float>(static_cast<int>(hh));
  const float p = v * (1 - s), q = v * (1 - s * f), t = v * (1 - s * (1 - f));
  switch (i) {
    case 0: return {v, t, p};
    case 1: return {q, v, p};
    case 2: return {p, v, t};
    case 3: return {p, q, v};
    case 4: return {t, p, v};
    default: return {v, p, q};
  }
}

// A poster: background, overlapping coloured rectangles/discs and rows of dark "text" bars.
// (u, v) in poster units [0,1]^2; w = footprint in poster units.
Eigen::Vector3f posterAlbedo(const Material& m, double u, double v, double w) {
  Eigen::Vector3f c = m.color_a;
  constexpr int kShapes = 9;
  for (int k = 0; k < kShapes; ++k) {
    const uint32_t h = hash3(k, 7, 11, m.seed);
    const double cx = hashUnit(hashU32(h + 1)), cy = 0.35 + 0.65 * hashUnit(hashU32(h + 2));
    const double sx = 0.05 + 0.25 * hashUnit(hashU32(h + 3)), sy = 0.05 + 0.25 * hashUnit(hashU32(h + 4));
    const Eigen::Vector3f col = hsv(static_cast<float>(hashUnit(hashU32(h + 5))),
                                    static_cast<float>(0.4 + 0.6 * hashUnit(hashU32(h + 6))),
                                    static_cast<float>(0.2 + 0.8 * hashUnit(hashU32(h + 7))));
    double cover;
    if (h & 1u) {  // rectangle
      cover = aaStep(-sx, u - cx, w) * aaStep(-sx, cx - u, w) * aaStep(-sy, v - cy, w) * aaStep(-sy, cy - v, w);
    } else {  // disc
      const double r = std::hypot(u - cx, v - cy);
      cover = aaStep(-std::min(sx, sy), -r, w);
    }
    c = mix(c, col, cover);
  }
  // Text block in the lower third: rows of words (bars of random length) -> corner-rich features.
  if (v > 0.05 && v < 0.32 && u > 0.06 && u < 0.94) {
    const double row_h = 0.035;
    const double row = (v - 0.05) / row_h;
    const int ri = static_cast<int>(std::floor(row));
    const double in_row = filteredPulse(row, 0.55, w / row_h);  // glyph height 55 % of the line
    const double word_len = 0.05;
    const double wu = (u - 0.06) / word_len + 0.37 * ri;
    const int wi = static_cast<int>(std::floor(wu));
    const double fill = 0.5 + 0.45 * hashUnit(hash3(wi, ri, 3, m.seed));
    const double in_word = filteredPulse(wu, fill, w / word_len);
    // Letter strokes inside a word.
    const double strokes = 0.5 + 0.5 * filteredSquare(u / 0.006, w / 0.006);
    c = mix(c, m.color_b, in_row * in_word * (0.55 + 0.45 * strokes));
  }
  return c;
}

// ---------------------------------------------------------------------------------------------
// Geometry helpers
// ---------------------------------------------------------------------------------------------

Eigen::Matrix3d yawRotation(double yaw) { return Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix(); }

// Ray / oriented box (slab method in the box frame). Returns the entry distance (or the exit
// distance when the origin is inside) within (t_min, t_max).
// (c, s) = (cos yaw, sin yaw): the box frame is rotated by yaw about z, so box_from_world is the
// 2D rotation by -yaw in the xy plane.
bool intersectBox(const SceneBox& b, double c, double s, const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                  double t_min, double t_max, double* t_out, int* axis_out, double* sign_out) {
  const Eigen::Vector3d q = o - b.center;
  const Eigen::Vector3d ol(c * q.x() + s * q.y(), -s * q.x() + c * q.y(), q.z());
  const Eigen::Vector3d dl(c * d.x() + s * d.y(), -s * d.x() + c * d.y(), d.z());
  double tn = -1e300, tf = 1e300;
  int an = -1, af = -1;
  for (int k = 0; k < 3; ++k) {
    if (std::abs(dl[k]) < 1e-15) {
      if (std::abs(ol[k]) > b.half[k]) return false;
      continue;
    }
    double t1 = (-b.half[k] - ol[k]) / dl[k], t2 = (b.half[k] - ol[k]) / dl[k];
    if (t1 > t2) std::swap(t1, t2);
    if (t1 > tn) { tn = t1; an = k; }
    if (t2 < tf) { tf = t2; af = k; }
    if (tn > tf || tn >= t_max || tf <= t_min) return false;
  }
  double t;
  int axis;
  if (tn > t_min) { t = tn; axis = an; }
  else if (tf > t_min) { t = tf; axis = af; }
  else return false;
  if (t >= t_max || axis < 0) return false;
  *t_out = t;
  *axis_out = axis;
  const double pk = ol[axis] + t * dl[axis];
  *sign_out = pk >= 0 ? 1.0 : -1.0;
  return true;
}

bool intersectSphere(const SceneSphere& s, const Eigen::Vector3d& o, const Eigen::Vector3d& d, double t_min,
                     double t_max, double* t_out) {
  const Eigen::Vector3d oc = o - s.center;
  const double a = d.squaredNorm(), b = d.dot(oc), c = oc.squaredNorm() - s.radius * s.radius;
  const double disc = b * b - a * c;
  if (disc < 0) return false;
  const double sq = std::sqrt(disc);
  double t = (-b - sq) / a;
  if (t <= t_min) t = (-b + sq) / a;
  if (t <= t_min || t >= t_max) return false;
  *t_out = t;
  return true;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Room construction
// ---------------------------------------------------------------------------------------------

SyntheticRoom::SyntheticRoom(const RoomOptions& options, uint32_t seed) : options_(options) {
  options_.Check();
  std::mt19937 rng(seed);
  // std::mt19937's output is fixed by the standard, std::uniform_real_distribution's mapping is not:
  // map the 32-bit words by hand so that rooms are identical with every standard library.
  auto uni = [&](double a, double b) { return a + (b - a) * ((static_cast<double>(rng()) + 0.5) / 4294967296.0); };
  auto color = [&](float h_lo, float h_hi, float s_lo, float s_hi, float v_lo, float v_hi) {
    return hsv(static_cast<float>(uni(h_lo, h_hi)), static_cast<float>(uni(s_lo, s_hi)),
               static_cast<float>(uni(v_lo, v_hi)));
  };
  auto nextSeed = [&]() { return static_cast<uint32_t>(rng()); };
  const Eigen::Vector3d S = options_.size;

  // Shell: plaster walls in two tones, plank floor, tiled ceiling.
  for (int i = 0; i < 4; ++i) {
    // Two brick walls and two wallpapered walls (mortar lines and motifs are corner-rich at every
    // distance in the room; plaster alone is too smooth for ORB).
    walls_[i].kind = (i % 2 == 0) ? TextureKind::kBrick : TextureKind::kWallpaper;
    walls_[i].color_a = color(0.0f, 1.0f, 0.05f, 0.3f, 0.55f, 0.85f);
    walls_[i].color_b = color(0.0f, 1.0f, 0.2f, 0.6f, 0.25f, 0.5f);
    walls_[i].scale = (i % 2 == 0) ? uni(0.2, 0.28) : uni(0.12, 0.2);  // brick length / motif period
    walls_[i].seed = nextSeed();
  }
  walls_[4] = {TextureKind::kWoodPlanks, color(0.05f, 0.1f, 0.4f, 0.7f, 0.35f, 0.6f),
               color(0.04f, 0.09f, 0.5f, 0.8f, 0.12f, 0.3f), uni(0.12, 0.2), nextSeed()};
  walls_[5] = {TextureKind::kCeilingTiles, color(0.0f, 1.0f, 0.0f, 0.1f, 0.75f, 0.9f),
               color(0.0f, 1.0f, 0.0f, 0.2f, 0.3f, 0.45f), 0.6, nextSeed()};

  // Furniture stands along the walls (within 1 m of them) so that the room's centre stays free for
  // the camera: a position along a wall -> (centre, yaw).
  auto alongWall = [&](double depth, double width, double* yaw) {
    const int wall = static_cast<int>(rng() % 4u);
    const double margin = 0.05 + 0.5 * depth;
    Eigen::Vector3d c;
    switch (wall) {
      case 0: c = {margin, uni(0.5 + width / 2, S.y() - 0.5 - width / 2), 0}; *yaw = M_PI / 2; break;
      case 1: c = {S.x() - margin, uni(0.5 + width / 2, S.y() - 0.5 - width / 2), 0}; *yaw = M_PI / 2; break;
      case 2: c = {uni(0.5 + width / 2, S.x() - 0.5 - width / 2), margin, 0}; *yaw = 0; break;
      default: c = {uni(0.5 + width / 2, S.x() - 0.5 - width / 2), S.y() - margin, 0}; *yaw = 0; break;
    }
    *yaw += uni(-0.08, 0.08);  // not perfectly aligned
    return c;
  };
  auto woodMat = [&]() {
    return Material{TextureKind::kWood, color(0.05f, 0.11f, 0.4f, 0.8f, 0.3f, 0.65f),
                    color(0.04f, 0.1f, 0.5f, 0.9f, 0.1f, 0.3f), uni(0.02, 0.05), nextSeed()};
  };
  auto addBox = [&](const Eigen::Vector3d& c, const Eigen::Vector3d& half, double yaw, const Material& m) {
    SceneBox b;
    b.center = c;
    b.half = half;
    b.yaw = yaw;
    b.material = m;
    boxes_.push_back(b);
  };

  // Two tables (top + four legs) with objects on them.
  for (int k = 0; k < 2; ++k) {
    double yaw = 0;
    const double w = uni(1.0, 1.6), dpt = uni(0.6, 0.8), h = uni(0.7, 0.78);
    Eigen::Vector3d c = alongWall(dpt, w, &yaw);
    const Material top = woodMat();
    const Eigen::Matrix3d R = yawRotation(yaw);
    addBox(c + Eigen::Vector3d(0, 0, h - 0.02), {w / 2, dpt / 2, 0.02}, yaw, top);
    for (int l = 0; l < 4; ++l) {
      const Eigen::Vector3d off((l & 1 ? 1 : -1) * (w / 2 - 0.05), (l & 2 ? 1 : -1) * (dpt / 2 - 0.05), (h - 0.04) / 2);
      addBox(c + R * off, {0.025, 0.025, (h - 0.04) / 2}, yaw, top);
    }
    // Items on the table: books/boxes and a ball.
    for (int i = 0; i < 3; ++i) {
      const Eigen::Vector3d hh(uni(0.06, 0.15), uni(0.05, 0.12), uni(0.03, 0.12));
      const Eigen::Vector3d off(uni(-w / 2 + 0.15, w / 2 - 0.15), uni(-dpt / 2 + 0.12, dpt / 2 - 0.12), h + hh.z());
      addBox(c + R * off, hh, yaw + uni(-0.6, 0.6),
             Material{TextureKind::kCardboard, color(0.0f, 1.0f, 0.3f, 0.9f, 0.3f, 0.9f),
                      color(0.0f, 1.0f, 0.0f, 0.3f, 0.05f, 0.95f), uni(0.02, 0.05), nextSeed()});
    }
  }
  // A shelf unit: two sides, back, four shelves.
  {
    double yaw = 0;
    const double w = uni(0.8, 1.2), dpt = 0.35, h = uni(1.6, 2.0);
    const Eigen::Vector3d c = alongWall(dpt, w, &yaw);
    const Eigen::Matrix3d R = yawRotation(yaw);
    const Material m = woodMat();
    addBox(c + R * Eigen::Vector3d(-w / 2, 0, h / 2), {0.015, dpt / 2, h / 2}, yaw, m);
    addBox(c + R * Eigen::Vector3d(w / 2, 0, h / 2), {0.015, dpt / 2, h / 2}, yaw, m);
    for (int s = 0; s < 4; ++s) {
      const double z = 0.1 + s * (h - 0.15) / 3.0;
      addBox(c + R * Eigen::Vector3d(0, 0, z), {w / 2, dpt / 2, 0.015}, yaw, m);
      // Books on each shelf but the top one.
      if (s == 3) continue;
      double x = -w / 2 + 0.05;
      while (x < w / 2 - 0.08) {
        const double bw = uni(0.02, 0.05), bh = uni(0.15, 0.28);
        addBox(c + R * Eigen::Vector3d(x + bw / 2, uni(-0.04, 0.04), z + 0.015 + bh / 2), {bw / 2, 0.1, bh / 2}, yaw,
               Material{TextureKind::kCardboard, color(0.0f, 1.0f, 0.4f, 0.9f, 0.2f, 0.8f),
                        color(0.0f, 1.0f, 0.0f, 0.2f, 0.8f, 1.0f), 0.02, nextSeed()});
        x += bw + uni(0.0, 0.015);
      }
    }
  }
  // Cabinets, a sofa-like block and floor clutter.
  for (int k = 0; k < options_.boxes; ++k) {
    double yaw = 0;
    const bool big = k < options_.boxes / 3;
    const Eigen::Vector3d half = big ? Eigen::Vector3d(uni(0.3, 0.6), uni(0.2, 0.35), uni(0.25, 0.5))
                                     : Eigen::Vector3d(uni(0.08, 0.25), uni(0.08, 0.25), uni(0.08, 0.25));
    Eigen::Vector3d c = alongWall(2 * half.y() + (big ? 0.0 : uni(0.0, 0.4)), 2 * half.x(), &yaw);
    c.z() = half.z();
    const int kind = static_cast<int>(rng() % 3u);
    Material m;
    if (kind == 0) m = woodMat();
    else if (kind == 1)
      m = Material{TextureKind::kFabric, color(0.0f, 1.0f, 0.3f, 0.8f, 0.2f, 0.7f), color(0.0f, 1.0f, 0.2f, 0.8f, 0.1f, 0.5f),
                   uni(0.005, 0.015), nextSeed()};
    else
      m = Material{TextureKind::kCardboard, color(0.07f, 0.1f, 0.4f, 0.6f, 0.45f, 0.7f),
                   color(0.0f, 1.0f, 0.0f, 0.9f, 0.05f, 0.9f), uni(0.02, 0.05), nextSeed()};
    addBox(c, half, yaw + (big ? 0.0 : uni(-0.5, 0.5)), m);
  }
  // Posters: thin boxes (5 mm) on the walls, 0.9-1.9 m high.
  for (int k = 0; k < options_.posters; ++k) {
    const int wall = k % 4;
    const double pw = uni(0.4, 0.9), ph = uni(0.4, 0.8), thick = 0.0025;
    const double zc = uni(0.9 + ph / 2, std::max(0.9 + ph / 2, S.z() - 0.25 - ph / 2));
    Eigen::Vector3d c;
    double yaw;
    const double along = (wall < 2) ? uni(0.3 + pw / 2, S.y() - 0.3 - pw / 2) : uni(0.3 + pw / 2, S.x() - 0.3 - pw / 2);
    switch (wall) {
      case 0: c = {thick, along, zc}; yaw = M_PI / 2; break;
      case 1: c = {S.x() - thick, along, zc}; yaw = M_PI / 2; break;
      case 2: c = {along, thick, zc}; yaw = 0; break;
      default: c = {along, S.y() - thick, zc}; yaw = 0; break;
    }
    SceneBox b;
    b.center = c;
    b.half = {pw / 2, thick, ph / 2};
    b.yaw = yaw;
    b.removable = false;
    b.material = Material{TextureKind::kPoster, color(0.0f, 1.0f, 0.0f, 0.5f, 0.6f, 1.0f),
                          color(0.0f, 1.0f, 0.0f, 0.5f, 0.0f, 0.15f), pw, nextSeed()};
    boxes_.push_back(b);
  }
  // Balls: on the floor near walls and on furniture tops.
  for (int k = 0; k < options_.spheres; ++k) {
    SceneSphere s;
    s.radius = uni(0.06, 0.2);
    double yaw = 0;
    s.center = alongWall(2 * s.radius + uni(0.0, 0.5), 2 * s.radius, &yaw);
    s.center.z() = s.radius;
    s.material = Material{k % 2 ? TextureKind::kMarble : TextureKind::kFabric, color(0.0f, 1.0f, 0.3f, 0.9f, 0.4f, 0.9f),
                          color(0.0f, 1.0f, 0.3f, 0.9f, 0.1f, 0.5f), uni(0.02, 0.06), nextSeed()};
    spheres_.push_back(s);
  }
  // Two ceiling lights on the room's long axis, 0.1 m below the ceiling (two shadow rays per pixel
  // keep 300 VGA frames well under a minute on 2 cores). Intensity: irradiance I / d^2 ~ 0.5 on the
  // floor below a light (d ~ ceiling height).
  const int long_axis = S.x() >= S.y() ? 0 : 1;
  for (int i = 0; i < 2; ++i) {
    Eigen::Vector3d L(0.5 * S.x(), 0.5 * S.y(), S.z() - 0.1);
    L[long_axis] = S[long_axis] * (0.3 + 0.4 * i);
    lights_.push_back({L, 0.5 * S.z() * S.z()});
  }
  buildAccel();
}

int SyntheticRoom::clearAround(const std::vector<Eigen::Vector3d>& cams, double clearance) {
  auto boxNear = [&](const SceneBox& b) {
    const Eigen::Matrix3d Rt = yawRotation(-b.yaw);
    for (const Eigen::Vector3d& p : cams) {
      const Eigen::Vector3d q = (Rt * (p - b.center)).cwiseAbs() - b.half;
      if (q.cwiseMax(0.0).norm() < clearance) return true;  // distance from p to the box
    }
    return false;
  };
  auto sphereNear = [&](const SceneSphere& s) {
    for (const Eigen::Vector3d& p : cams)
      if ((p - s.center).norm() - s.radius < clearance) return true;
    return false;
  };
  const size_t nb = boxes_.size(), ns = spheres_.size();
  boxes_.erase(std::remove_if(boxes_.begin(), boxes_.end(), [&](const SceneBox& b) { return b.removable && boxNear(b); }),
               boxes_.end());
  spheres_.erase(std::remove_if(spheres_.begin(), spheres_.end(), sphereNear), spheres_.end());
  buildAccel();
  return static_cast<int>((nb - boxes_.size()) + (ns - spheres_.size()));
}

// ---------------------------------------------------------------------------------------------
// Ray casting
// ---------------------------------------------------------------------------------------------

void SyntheticRoom::buildAccel() {
  prims_.clear();
  nodes_.clear();
  box_Rt_.clear();
  box_cs_.clear();
  for (size_t i = 0; i < boxes_.size(); ++i) {
    const SceneBox& b = boxes_[i];
    const Eigen::Matrix3d R = yawRotation(b.yaw);
    box_Rt_.push_back(R.transpose());
    box_cs_.emplace_back(std::cos(b.yaw), std::sin(b.yaw));
    // World AABB of the rotated box: half extents |R| * half.
    const Eigen::Vector3d ext = R.cwiseAbs() * b.half;
    prims_.push_back({0, static_cast<int>(i), b.center - ext, b.center + ext});
  }
  for (size_t i = 0; i < spheres_.size(); ++i) {
    const SceneSphere& sp = spheres_[i];
    const Eigen::Vector3d r = Eigen::Vector3d::Constant(sp.radius);
    prims_.push_back({1, static_cast<int>(i), sp.center - r, sp.center + r});
  }
  if (!prims_.empty()) buildNode(0, static_cast<int>(prims_.size()));
}

int SyntheticRoom::buildNode(int first, int count) {
  Node node;
  node.lo = prims_[static_cast<size_t>(first)].lo;
  node.hi = prims_[static_cast<size_t>(first)].hi;
  Eigen::Vector3d clo = 0.5 * (node.lo + node.hi), chi = clo;
  for (int i = first; i < first + count; ++i) {
    const Prim& p = prims_[static_cast<size_t>(i)];
    node.lo = node.lo.cwiseMin(p.lo);
    node.hi = node.hi.cwiseMax(p.hi);
    const Eigen::Vector3d c = 0.5 * (p.lo + p.hi);
    clo = clo.cwiseMin(c);
    chi = chi.cwiseMax(c);
  }
  const int id = static_cast<int>(nodes_.size());
  nodes_.push_back(node);
  constexpr int kLeafSize = 2;
  if (count <= kLeafSize) {
    nodes_[static_cast<size_t>(id)].first = first;
    nodes_[static_cast<size_t>(id)].count = count;
    return id;
  }
  // Binned surface-area heuristic (16 bins per axis): split where area(L) n_L + area(R) n_R is
  // least. Furniture stands along the four walls, and SAH separates those clusters where a median
  // split would leave two long, overlapping boxes. Falls back to a median split.
  auto area = [](const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
    const Eigen::Vector3d e = (hi - lo).cwiseMax(0.0);
    return e.x() * e.y() + e.y() * e.z() + e.z() * e.x();
  };
  constexpr int kBins = 16;
  double best_cost = 1e300;
  int best_axis = -1;
  double best_split = 0;
  for (int ax = 0; ax < 3; ++ax) {
    const double extent = chi[ax] - clo[ax];
    if (extent <= 1e-12) continue;
    Eigen::Vector3d blo[kBins], bhi[kBins];
    int bn[kBins] = {0};
    for (int b = 0; b < kBins; ++b) {
      blo[b] = Eigen::Vector3d::Constant(1e300);
      bhi[b] = Eigen::Vector3d::Constant(-1e300);
    }
    for (int i = first; i < first + count; ++i) {
      const Prim& p = prims_[static_cast<size_t>(i)];
      const double c = 0.5 * (p.lo[ax] + p.hi[ax]);
      const int b = std::min(kBins - 1, static_cast<int>((c - clo[ax]) / extent * kBins));
      ++bn[b];
      blo[b] = blo[b].cwiseMin(p.lo);
      bhi[b] = bhi[b].cwiseMax(p.hi);
    }
    for (int split = 1; split < kBins; ++split) {
      Eigen::Vector3d llo = Eigen::Vector3d::Constant(1e300), lhi = Eigen::Vector3d::Constant(-1e300);
      Eigen::Vector3d rlo = llo, rhi = lhi;
      int nl = 0, nr = 0;
      for (int b = 0; b < kBins; ++b) {
        if (bn[b] == 0) continue;
        if (b < split) {
          nl += bn[b];
          llo = llo.cwiseMin(blo[b]);
          lhi = lhi.cwiseMax(bhi[b]);
        } else {
          nr += bn[b];
          rlo = rlo.cwiseMin(blo[b]);
          rhi = rhi.cwiseMax(bhi[b]);
        }
      }
      if (nl == 0 || nr == 0) continue;
      const double cost = area(llo, lhi) * nl + area(rlo, rhi) * nr;
      if (cost < best_cost) {
        best_cost = cost;
        best_axis = ax;
        best_split = clo[ax] + extent * split / kBins;
      }
    }
  }
  int half = count / 2;
  if (best_axis >= 0) {
    const int ax = best_axis;
    auto mid = std::partition(prims_.begin() + first, prims_.begin() + first + count,
                              [&](const Prim& p) { return 0.5 * (p.lo[ax] + p.hi[ax]) < best_split; });
    half = static_cast<int>(mid - (prims_.begin() + first));
  }
  if (half <= 0 || half >= count) {
    int axis = 0;
    (chi - clo).maxCoeff(&axis);
    half = count / 2;
    std::nth_element(prims_.begin() + first, prims_.begin() + first + half, prims_.begin() + first + count,
                     [axis](const Prim& x, const Prim& y) { return x.lo[axis] + x.hi[axis] < y.lo[axis] + y.hi[axis]; });
  }
  const int l = buildNode(first, half);
  const int r = buildNode(first + half, count - half);
  nodes_[static_cast<size_t>(id)].left = l;
  nodes_[static_cast<size_t>(id)].right = r;
  return id;
}

namespace {
// Slab test of an AABB against the ray interval (t_min, t_max); returns the entry distance.
inline bool slabTest(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, const Eigen::Vector3d& o,
                     const Eigen::Vector3d& inv, double t_min, double t_max, double* t_entry) {
  double t0 = t_min, t1 = t_max;
  for (int k = 0; k < 3; ++k) {
    double ta = (lo[k] - o[k]) * inv[k], tb = (hi[k] - o[k]) * inv[k];
    if (std::isnan(ta) || std::isnan(tb)) {  // 0 * inf: ray parallel to and on a slab plane
      if (o[k] < lo[k] || o[k] > hi[k]) return false;
      continue;
    }
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta);
    t1 = std::min(t1, tb);
    if (t0 > t1) return false;
  }
  *t_entry = t0;
  return true;
}
}  // namespace

int SyntheticRoom::traverse(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double t_min, double* t_best,
                            bool any_hit, int* axis_out, double* sign_out) const {
  if (nodes_.empty()) return -1;
  const Eigen::Vector3d inv(1.0 / d.x(), 1.0 / d.y(), 1.0 / d.z());  // +-inf for zero components is fine
  // Front-to-back traversal: the nearer child is visited first and subtrees entered beyond the
  // current best hit are skipped.
  struct Entry {
    int node;
    double t;
  };
  Entry stack[64];
  int sp = 0;
  double t_root;
  if (!slabTest(nodes_[0].lo, nodes_[0].hi, o, inv, t_min, *t_best, &t_root)) return -1;
  stack[sp++] = {0, t_root};
  int best = -1;
  while (sp > 0) {
    const Entry e = stack[--sp];
    if (e.t > *t_best) continue;
    const Node& n = nodes_[static_cast<size_t>(e.node)];
    if (n.count == 0) {
      double tl = 0, tr = 0;
      const Node& L = nodes_[static_cast<size_t>(n.left)];
      const Node& R = nodes_[static_cast<size_t>(n.right)];
      const bool hl = slabTest(L.lo, L.hi, o, inv, t_min, *t_best, &tl);
      const bool hr = slabTest(R.lo, R.hi, o, inv, t_min, *t_best, &tr);
      if (hl && hr) {
        if (tl <= tr) {
          stack[sp++] = {n.right, tr};
          stack[sp++] = {n.left, tl};
        } else {
          stack[sp++] = {n.left, tl};
          stack[sp++] = {n.right, tr};
        }
      } else if (hl) {
        stack[sp++] = {n.left, tl};
      } else if (hr) {
        stack[sp++] = {n.right, tr};
      }
      continue;
    }
    for (int i = n.first; i < n.first + n.count; ++i) {
      const Prim& p = prims_[static_cast<size_t>(i)];
      double t, s = 1;
      int a = -1;
      bool h;
      if (p.type == 0)
        h = intersectBox(boxes_[static_cast<size_t>(p.index)], box_cs_[static_cast<size_t>(p.index)].first,
                         box_cs_[static_cast<size_t>(p.index)].second, o, d, t_min, *t_best, &t, &a, &s);
      else
        h = intersectSphere(spheres_[static_cast<size_t>(p.index)], o, d, t_min, *t_best, &t);
      if (h) {
        *t_best = t;
        best = i;
        *axis_out = a;
        *sign_out = s;
        if (any_hit) return best;
      }
    }
  }
  return best;
}

bool SyntheticRoom::intersect(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double t_min, double t_max,
                              RayHit* hit) const {
  const Eigen::Vector3d S = options_.size;
  // Shell: the ray leaves the interior box [0, S] through the face with the smallest exit distance.
  double t_best = t_max;
  int axis = -1;
  double sign = 1;
  bool shell = false;
  for (int k = 0; k < 3; ++k) {
    if (std::abs(d[k]) < 1e-15) continue;
    const double t = ((d[k] > 0 ? S[k] : 0.0) - o[k]) / d[k];
    if (t > t_min && t < t_best) {
      t_best = t;
      shell = true;
      axis = k;
      sign = d[k] > 0 ? 1.0 : -1.0;
    }
  }
  int obj_axis = -1;
  double obj_sign = 1;
  const int pi = traverse(o, d, t_min, &t_best, false, &obj_axis, &obj_sign);
  if (pi < 0 && !shell) return false;
  hit->t = t_best;
  hit->point = o + t_best * d;
  if (pi < 0) {
    const int face = axis * 2 + (sign > 0 ? 1 : 0);  // -x,+x,-y,+y,-z(floor),+z(ceiling)
    hit->material = &walls_[face];
    hit->normal = Eigen::Vector3d::Zero();
    hit->normal[axis] = -sign;  // inward
    const Eigen::Vector3d& p = hit->point;
    hit->uv = axis == 0 ? Eigen::Vector2d(p.y(), p.z()) : axis == 1 ? Eigen::Vector2d(p.x(), p.z())
                                                                   : Eigen::Vector2d(p.x(), p.y());
    hit->local = p;
  } else if (prims_[static_cast<size_t>(pi)].type == 0) {
    const size_t bi = static_cast<size_t>(prims_[static_cast<size_t>(pi)].index);
    const SceneBox& b = boxes_[bi];
    const Eigen::Matrix3d& Rt = box_Rt_[bi];
    Eigen::Vector3d nl = Eigen::Vector3d::Zero();
    nl[obj_axis] = obj_sign;
    hit->normal = Rt.transpose() * nl;
    hit->material = &b.material;
    hit->local = Rt * (hit->point - b.center);
    const Eigen::Vector3d& q = hit->local;
    hit->uv = obj_axis == 0 ? Eigen::Vector2d(q.y(), q.z()) : obj_axis == 1 ? Eigen::Vector2d(q.x(), q.z())
                                                                           : Eigen::Vector2d(q.x(), q.y());
    if (b.material.kind == TextureKind::kPoster) {
      // Poster units: u across [0,1] over the width, v up [0,1] over the height.
      hit->uv = Eigen::Vector2d((q.x() / b.half.x() + 1) * 0.5, (q.z() / b.half.z() + 1) * 0.5);
    }
  } else {
    const SceneSphere& s = spheres_[static_cast<size_t>(prims_[static_cast<size_t>(pi)].index)];
    hit->normal = (hit->point - s.center) / s.radius;
    hit->material = &s.material;
    hit->local = hit->point - s.center;
    hit->uv = Eigen::Vector2d(std::atan2(hit->local.y(), hit->local.x()) * s.radius, hit->local.z());
  }
  if (hit->normal.dot(d) > 0) hit->normal = -hit->normal;
  return true;
}

bool SyntheticRoom::occluded(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double t_min, double t_max) const {
  double t = t_max, s;
  int a;
  return traverse(o, d, t_min, &t, true, &a, &s) >= 0;
}

Eigen::Vector3f SyntheticRoom::albedo(const RayHit& hit, double fp) const {
  const Material& m = *hit.material;
  const Eigen::Vector3d p3 = hit.local;
  const double u = hit.uv.x(), v = hit.uv.y();
  switch (m.kind) {
    case TextureKind::kPlaster: {
      // Paint with large blotches (second colour), mid-scale mottling and fine grain.
      const double blot = valueNoise(p3 / m.scale, m.seed) * 0.6 + 0.4 * valueNoise(p3 * (2.3 / m.scale), m.seed + 5);
      Eigen::Vector3f c = mix(m.color_a, m.color_b, (blot - 0.55) / 0.12 + 0.5);
      const double fine = fbm(p3, 4.0, 9, fp, m.seed + 17);
      return c * static_cast<float>(1.0 + 0.7 * fine);
    }
    case TextureKind::kBrick: {
      // Running bond: bricks scale x scale/3, rows offset by half a brick, 1 cm mortar.
      const double bl = m.scale, bh = m.scale / 3.0;
      const double row = v / bh;
      const int ri = static_cast<int>(std::floor(row));
      const double col = u / bl + 0.5 * (ri & 1);
      const int ci = static_cast<int>(std::floor(col));
      const double var = hashUnit(hash3(ci, ri, 5, m.seed));
      Eigen::Vector3f c = mix(m.color_a, m.color_b, 0.2 + 0.6 * var);
      c *= static_cast<float>(1.0 + 0.6 * fbm(p3, 12.0, 6, fp, m.seed + 3));
      const double mortar = std::max(filteredPulse(row, 0.01 / bh, fp / bh), filteredPulse(col, 0.01 / bl, fp / bl));
      return mix(c, Eigen::Vector3f(0.75f, 0.73f, 0.7f), mortar);
    }
    case TextureKind::kWallpaper: {
      // Diamond lattice (checker rotated 45 deg) with a dot motif, over soft paint blotches.
      const double blot = valueNoise(p3 / 0.7, m.seed);
      const Eigen::Vector3f base = mix(m.color_a, m.color_a * 0.8f, blot);
      const double a = (u + v) / m.scale, b = (u - v) / m.scale;
      const double diamonds = filteredChecker(a, b, 1.41421356 * fp / m.scale);
      Eigen::Vector3f c = mix(base, m.color_b, 0.55 * diamonds);
      const double cu = (u / m.scale) - std::floor(u / m.scale) - 0.5, cv = (v / m.scale) - std::floor(v / m.scale) - 0.5;
      const double dot = aaStep(-0.12, -std::hypot(cu, cv), fp / m.scale);
      c = mix(c, m.color_b * 0.4f, dot);
      return c * static_cast<float>(1.0 + 0.4 * fbm(p3, 8.0, 6, fp, m.seed + 11));
    }
    case TextureKind::kWoodPlanks: {
      const double pw = m.scale, pl = 6 * m.scale;  // plank width / length
      const double row = u / pw;
      const int ri = static_cast<int>(std::floor(row));
      const double along = v / pl + 0.37 * ri;
      const int ci = static_cast<int>(std::floor(along));
      const double var = hashUnit(hash3(ri, ci, 1, m.seed));
      Eigen::Vector3f c = mix(m.color_a, m.color_b, 0.15 + 0.5 * var);
      // Grain: noise stretched along the plank (v) direction.
      const Eigen::Vector3d gp(u * 40.0, v * 2.0, ri * 7.0 + ci * 3.0);
      const double grain = fbm(gp, 1.0, 6, fp * 40.0, m.seed + 3);
      c *= static_cast<float>(1.0 + 0.8 * grain);
      const double seam = std::max(filteredPulse(row, 0.04, fp / pw), filteredPulse(along, 0.006, fp / pl));
      return mix(c, m.color_b * 0.3f, seam);
    }
    case TextureKind::kCeilingTiles: {
      const double grout = std::max(filteredPulse(u / m.scale, 0.03, fp / m.scale), filteredPulse(v / m.scale, 0.03, fp / m.scale));
      const double speck = fbm(Eigen::Vector3d(u, v, 0.0), 20.0, 6, fp, m.seed);
      const Eigen::Vector3f c = m.color_a * static_cast<float>(1.0 + 0.6 * speck);
      return mix(c, m.color_b, grout);
    }
    case TextureKind::kWood: {
      const double warp = fbm(p3, 3.0, 4, fp, m.seed);
      const double rings = (p3.y() + p3.z() * 0.3 + 0.3 * warp) / m.scale;
      const double band = 0.5 + 0.5 * filteredSquare(rings, fp / m.scale);
      Eigen::Vector3f c = mix(m.color_a, m.color_b, 0.25 + 0.5 * band);
      return c * static_cast<float>(1.0 + 0.5 * fbm(p3, 30.0, 5, fp, m.seed + 9));
    }
    case TextureKind::kCardboard: {
      Eigen::Vector3f c = m.color_a * static_cast<float>(1.0 + 0.6 * fbm(p3, 15.0, 6, fp, m.seed));
      // Printed pattern: a checkerboard over the whole face.
      const double ch = filteredChecker(u / m.scale, v / m.scale, fp / m.scale);
      return mix(c, m.color_b, 0.65 * ch);
    }
    case TextureKind::kFabric: {
      const double weave = filteredChecker(u / m.scale, v / m.scale, fp / m.scale);
      const Eigen::Vector3f c = mix(m.color_a, m.color_b, 0.5 + 0.9 * fbm(p3, 3.0, 7, fp, m.seed));
      return c * static_cast<float>(0.85 + 0.3 * weave);
    }
    case TextureKind::kPoster:
      return posterAlbedo(m, u, v, fp / std::max(1e-3, m.scale));
    case TextureKind::kMarble: {
      const double w = fbm(p3, 4.0, 7, fp, m.seed);
      const double vein = 0.5 + 0.5 * std::sin((p3.x() + p3.z()) / m.scale + 8.0 * w);
      return mix(m.color_a, m.color_b, std::pow(vein, 3.0));
    }
  }
  return m.color_a;
}

Eigen::Vector3f SyntheticRoom::shade(const RayHit& hit, double footprint) const {
  const Eigen::Vector3f a = albedo(hit, footprint);
  double irr = options_.ambient;
  const Eigen::Vector3d p = hit.point + 1e-4 * hit.normal;  // offset against self-shadowing
  for (const PointLight& L : lights_) {
    const Eigen::Vector3d to = L.position - p;
    const double d2 = to.squaredNorm();
    const double cosl = hit.normal.dot(to) / std::sqrt(d2);
    if (cosl <= 0) continue;
    if (options_.shadows && occluded(p, to, 1e-6, 1.0)) continue;
    irr += L.intensity * cosl / d2;
  }
  return a.cwiseMax(0.0f) * static_cast<float>(irr);
}

}  // namespace geogs
