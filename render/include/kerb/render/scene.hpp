// What a frame shows, built from simulation state without changing it: the ground, the road (a
// render mesh decimated by curvature, with lane edges and dashed centre markings) or the
// intersection's roads, and the cars as shaded boxes with wheels that show the steer angle.
#pragma once

#include <cstddef>
#include <span>
#include <string>
#include <vector>

#include "kerb/render/gl_context.hpp"
#include "kerb/sim/intersection.hpp"
#include "kerb/sim/road.hpp"
#include "kerb/sim/vehicle.hpp"

namespace kerb::render {

/// A colour, linear RGB in [0, 1].
struct Colour {
  float r = 1.0f, g = 1.0f, b = 1.0f;
};

/// A car to draw: its planar pose, steer angle and body roll.
struct CarPose {
  double x_m = 0.0, y_m = 0.0;  ///< CG position, east and north, m
  double yaw_rad = 0.0;         ///< heading, rad
  double steer_rad = 0.0;       ///< front-wheel angle, rad (left positive)
  double roll_rad = 0.0;        ///< body roll, rad (positive: leaning right), e.g. from the Bullet car
  Colour colour{0.80f, 0.10f, 0.10f};
};

/// A ring flat on the ground, e.g. where two vehicles collided.
struct GroundRing {
  double x_m = 0.0, y_m = 0.0;  ///< centre, east and north, m
  double radius_m = 4.0;        ///< outer radius, m (the ring is a fifth of it wide)
  Colour colour{1.0f, 0.15f, 0.1f};
};

/// Where the camera looks from.
enum class Camera {
  kChase,     ///< behind and above the followed car, looking ahead
  kTop,       ///< straight down over the followed car, its heading up
  kOverview,  ///< straight down over the whole road or intersection, north up
};

/// "chase", "top", "overview"; throws RenderError naming the choices otherwise.
Camera parse_camera(const std::string& name);

/// Distinct colours for up to 8 cars (learners, vehicles).
Colour car_colour(std::size_t index);

/// The static world and how to draw cars in it.
class Scene {
 public:
  /// A scene with only the ground (which is endless: the colour the frame is cleared to); the car's
  /// dimensions come from `vehicle`.
  explicit Scene(const sim::VehicleParams& vehicle);
  ~Scene();
  Scene(Scene&& other) noexcept;
  Scene(const Scene&) = delete;
  Scene& operator=(const Scene&) = delete;
  Scene& operator=(Scene&&) = delete;

  /// The closed-loop road: a render mesh keeping a sample where the heading has turned by 0.5
  /// degrees or 15 m have passed since the last kept one (the 0.015 m survey samples are far too
  /// dense to draw), with solid edge lines and a 3 m dash every 9 m on the centre line.
  void set_road(const sim::Road& road);
  /// The intersection's straight roads, with edge lines and dashed lane lines, and each vehicle's path
  /// as a thin line in its colour (car_colour of its index). The overview frames the paths from
  /// `approach_m` before their middle points to their exits: the crossing, not the empty roads.
  void set_intersection(const sim::IntersectionLayout& layout, double approach_m = 30.0);

  /// Draws one frame into `context` (begin_frame to finish_frame) and returns its RGBA pixels.
  /// `focus` is the car the chase and top cameras follow; `rings` lie on the ground under the cars.
  const std::uint8_t* draw(GlContext& context, std::span<const CarPose> cars, Camera camera,
                           std::size_t focus = 0, std::span<const GroundRing> rings = {}) const;

  /// Vertices of the static world (roads and markings), for tests and benchmarks.
  std::size_t static_vertex_count() const { return static_.size(); }

 private:
  struct Vertex {  // position and colour, lit once on the CPU (the sun does not move)
    float x, y, z, r, g, b;
  };
  void add_quad(std::vector<Vertex>& out, const float (&corners)[4][3], const float (&normal)[3],
                Colour c) const;
  void add_car(std::vector<Vertex>& out, const CarPose& car) const;

  sim::VehicleParams vehicle_;
  std::vector<Vertex> static_;
  mutable std::vector<Vertex> dynamic_;    // the cars of the current frame (kept to avoid reallocating)
  mutable std::uint64_t uploaded_to_ = 0;  // the id of the context holding static_ in a vertex buffer
  mutable unsigned static_buffer_ = 0;     // that buffer's name
  mutable std::size_t uploaded_count_ = 0;
  double min_x_ = -50.0, min_y_ = -50.0, max_x_ = 50.0, max_y_ = 50.0;  // extent of the roads, m
  double margin_m_ = 20.0;  // the overview's margin around that extent, m (the intersection: 5 m)
};

}  // namespace kerb::render
