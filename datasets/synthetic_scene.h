// A procedural indoor room for synthetic RGB-D sequences, ray-cast on the CPU.
//
// World frame: metres, z up (gravity -z), the room's interior is [0, size.x] x [0, size.y] x
// [0, size.z]. Geometry is analytic: the room shell (6 planes), oriented boxes (furniture, posters,
// clutter; rotated about z) and spheres. Every surface carries a procedural albedo texture with
// multi-scale detail (value-noise fBm, filtered checkers/tiles, planks, posters with shapes and
// "text" lines), band-limited to the pixel footprint so that it does not alias. Shading is
// Lambertian (view-independent, so every view of a point agrees: the right ground truth for 3DGS)
// from ceiling point lights with hard shadows, plus ambient.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <utility>
#include <vector>

namespace geogs {

enum class TextureKind : uint8_t {
  kPlaster, kBrick, kWallpaper, kWoodPlanks, kCeilingTiles, kWood, kCardboard, kFabric, kPoster, kMarble
};

struct Material {
  TextureKind kind = TextureKind::kPlaster;
  Eigen::Vector3f color_a{0.8f, 0.8f, 0.8f};  ///< linear RGB albedo, primary
  Eigen::Vector3f color_b{0.4f, 0.4f, 0.4f};  ///< linear RGB albedo, secondary
  double scale = 1.0;                          ///< pattern size in metres (tile, plank width, ...)
  uint32_t seed = 0;
};

/// Box with half extents `half`, centre `center`, rotated by `yaw` (radians) about world z.
struct SceneBox {
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  Eigen::Vector3d half = Eigen::Vector3d::Constant(0.5);
  double yaw = 0.0;
  Material material;
  bool removable = true;  ///< furniture/clutter may be removed to keep the camera path free
};

struct SceneSphere {
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  double radius = 0.1;
  Material material;
};

struct PointLight {
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
  double intensity = 1.0;  ///< radiant intensity scale: irradiance = intensity * cos / d^2
};

struct RoomOptions {
  Eigen::Vector3d size{6.0, 5.0, 2.8};  ///< interior extent x, y, z (m); 2.8 m is a typical ceiling
  int boxes = 10;       ///< furniture pieces and floor clutter besides tables/shelves (seeded)
  int posters = 16;     ///< posters on the walls (4 per wall: corner-rich texture at any heading)
  int spheres = 5;      ///< balls / objects
  bool shadows = true;  ///< shadow rays towards each light
  float ambient = 0.25f;  ///< ambient irradiance (fraction of white) so shadowed areas keep texture
  void Check() const;
};

struct RayHit {
  double t = 0;  ///< ray parameter; with a ray direction of z = 1 in the camera, t is the depth
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();  ///< unit, facing the ray origin
  Eigen::Vector3d point = Eigen::Vector3d::Zero();    ///< world
  Eigen::Vector2d uv = Eigen::Vector2d::Zero();        ///< surface coordinates (m) for 2D patterns
  Eigen::Vector3d local = Eigen::Vector3d::Zero();     ///< point in the primitive's frame (solid textures)
  const Material* material = nullptr;
};

class SyntheticRoom {
 public:
  /// Builds the room deterministically from `seed`.
  SyntheticRoom(const RoomOptions& options, uint32_t seed);

  /// Removes removable boxes and spheres whose bounds, grown by `clearance` metres, contain any of the
  /// given camera positions (so that a trajectory never starts inside furniture). Returns the count.
  int clearAround(const std::vector<Eigen::Vector3d>& camera_positions, double clearance);

  /// Nearest intersection with t in (t_min, t_max) of origin + t * dir (dir need not be unit).
  bool intersect(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, double t_min, double t_max,
                 RayHit* hit) const;
  /// True when something blocks the segment origin + t * dir, t in (t_min, t_max).
  bool occluded(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, double t_min, double t_max) const;

  /// Shaded linear RGB at a hit. `footprint` is the world size of a pixel at the hit (m): texture
  /// detail finer than it is faded out (band limiting).
  Eigen::Vector3f shade(const RayHit& hit, double footprint) const;
  /// Albedo only (linear RGB).
  Eigen::Vector3f albedo(const RayHit& hit, double footprint) const;

  const RoomOptions& options() const { return options_; }
  const std::vector<SceneBox>& boxes() const { return boxes_; }
  const std::vector<SceneSphere>& spheres() const { return spheres_; }
  const std::vector<PointLight>& lights() const { return lights_; }
  Eigen::Vector3d center() const { return 0.5 * options_.size; }

 private:
  // Bounding volume hierarchy over boxes and spheres (median split on the longest centroid axis),
  // rebuilt whenever the object set changes. Rays test the room shell directly, then the BVH with
  // the shell distance as the upper bound.
  struct Prim {
    int type;   ///< 0 box, 1 sphere
    int index;
    Eigen::Vector3d lo, hi;  ///< world AABB
  };
  struct Node {
    Eigen::Vector3d lo, hi;
    int left = -1, right = -1;  ///< children (inner node)
    int first = 0, count = 0;   ///< prims_[first, first + count) (leaf when count > 0)
  };
  void buildAccel();
  int buildNode(int first, int count);
  /// Nearest object hit in (t_min, *t_best); any_hit: stop at the first. Returns prim index or -1.
  int traverse(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double t_min, double* t_best, bool any_hit,
               int* axis, double* sign) const;

  std::vector<Prim> prims_;
  std::vector<Node> nodes_;
  std::vector<Eigen::Matrix3d> box_Rt_;  ///< box_from_world rotation per box
  std::vector<std::pair<double, double>> box_cs_;  ///< (cos yaw, sin yaw) per box
  RoomOptions options_;
  Material walls_[6];  ///< -x, +x, -y, +y, floor (-z), ceiling (+z)
  std::vector<SceneBox> boxes_;
  std::vector<SceneSphere> spheres_;
  std::vector<PointLight> lights_;
};

}  // namespace geogs
