#include "kerb/render/scene.hpp"

#define GL_GLEXT_PROTOTYPES 1
#include <GL/gl.h>
#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <numbers>

#include "kerb/sim/road.hpp"

namespace kerb::render {
namespace {

constexpr Colour kGround{0.30f, 0.46f, 0.24f};
constexpr Colour kAsphalt{0.27f, 0.27f, 0.29f};
constexpr Colour kMarking{0.93f, 0.93f, 0.90f};
constexpr Colour kSky{0.62f, 0.74f, 0.86f};
constexpr Colour kTyre{0.08f, 0.08f, 0.08f};
constexpr Colour kGlass{0.20f, 0.26f, 0.33f};
constexpr double kPi = std::numbers::pi;

using Mat4 = std::array<double, 16>;  // column-major, as OpenGL loads it

Mat4 perspective(double fovy_rad, double aspect, double near_m, double far_m) {
  const double f = 1.0 / std::tan(0.5 * fovy_rad);
  Mat4 m{};
  m[0] = f / aspect;
  m[5] = f;
  m[10] = (far_m + near_m) / (near_m - far_m);
  m[11] = -1.0;
  m[14] = 2.0 * far_m * near_m / (near_m - far_m);
  return m;
}

Mat4 look_at(const std::array<double, 3>& eye, const std::array<double, 3>& target,
             std::array<double, 3> up) {
  std::array<double, 3> f{target[0] - eye[0], target[1] - eye[1], target[2] - eye[2]};
  const auto normalize = [](std::array<double, 3>& v) {
    const double n = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    for (double& x : v) x /= n;
  };
  const auto cross = [](const std::array<double, 3>& a, const std::array<double, 3>& b) {
    return std::array<double, 3>{a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                                 a[0] * b[1] - a[1] * b[0]};
  };
  normalize(f);
  std::array<double, 3> s = cross(f, up);
  normalize(s);
  up = cross(s, f);
  Mat4 m{};
  m[0] = s[0], m[4] = s[1], m[8] = s[2];
  m[1] = up[0], m[5] = up[1], m[9] = up[2];
  m[2] = -f[0], m[6] = -f[1], m[10] = -f[2];
  m[12] = -(s[0] * eye[0] + s[1] * eye[1] + s[2] * eye[2]);
  m[13] = -(up[0] * eye[0] + up[1] * eye[1] + up[2] * eye[2]);
  m[14] = f[0] * eye[0] + f[1] * eye[1] + f[2] * eye[2];
  m[15] = 1.0;
  return m;
}

// Lambert shading under a fixed sun from the south-west, high, plus ambient light.
Colour lit(Colour c, const float (&n)[3]) {
  constexpr float kSun[3] = {-0.331f, -0.414f, 0.848f};  // (-0.4, -0.5, 1) normalized
  const float length = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
  const float lambert = std::max(0.0f, (n[0] * kSun[0] + n[1] * kSun[1] + n[2] * kSun[2]) / length);
  const float light = 0.45f + 0.65f * lambert;
  return {std::min(1.0f, c.r * light), std::min(1.0f, c.g * light), std::min(1.0f, c.b * light)};
}

}  // namespace

Camera parse_camera(const std::string& name) {
  if (name == "chase") return Camera::kChase;
  if (name == "top") return Camera::kTop;
  if (name == "overview") return Camera::kOverview;
  throw RenderError(fmt::format("--camera {}: not one of chase, top, overview", name));
}

Colour car_colour(std::size_t index) {
  static constexpr Colour kColours[] = {{0.85f, 0.12f, 0.10f}, {0.10f, 0.35f, 0.85f}, {0.95f, 0.75f, 0.10f},
                                        {0.60f, 0.20f, 0.75f}, {0.95f, 0.45f, 0.05f}, {0.05f, 0.65f, 0.65f},
                                        {0.90f, 0.90f, 0.92f}, {0.45f, 0.30f, 0.20f}};
  return kColours[index % std::size(kColours)];
}

Scene::Scene(const sim::VehicleParams& vehicle) : vehicle_(vehicle) {
  dynamic_.reserve(8 * 7 * 36);
}

Scene::~Scene() {
  // The buffer belongs to the context it was made in, known by its id (the context may be gone, and
  // another made at its address): deleted here if that context is current, else it goes with it.
  if (static_buffer_ && uploaded_to_ != 0 && GlContext::current_id() == uploaded_to_)
    glDeleteBuffers(1, &static_buffer_);
}

Scene::Scene(Scene&& other) noexcept
    : vehicle_(other.vehicle_),
      static_(std::move(other.static_)),
      dynamic_(std::move(other.dynamic_)),
      uploaded_to_(other.uploaded_to_),
      static_buffer_(other.static_buffer_),
      uploaded_count_(other.uploaded_count_),
      min_x_(other.min_x_),
      min_y_(other.min_y_),
      max_x_(other.max_x_),
      max_y_(other.max_y_),
      margin_m_(other.margin_m_) {
  other.uploaded_to_ = 0;
  other.static_buffer_ = 0;
}

void Scene::add_quad(std::vector<Vertex>& out, const float (&p)[4][3], const float (&n)[3], Colour c) const {
  const Colour shaded = lit(c, n);
  for (const int k : {0, 1, 2, 0, 2, 3})
    out.push_back({p[k][0], p[k][1], p[k][2], shaded.r, shaded.g, shaded.b});
}

void Scene::set_road(const sim::Road& road) {
  static_.clear();
  // Keep the samples where the heading has turned by 0.5 degrees or 15 m have passed.
  std::vector<std::size_t> kept{0};
  const std::size_t n = road.sample_count();
  for (std::size_t i = 1; i < n; ++i) {
    const sim::CentreSample& a = road.sample(kept.back());
    const sim::CentreSample& b = road.sample(i);
    const double turned = std::abs(sim::wrap_angle(b.heading_rad - a.heading_rad));
    if (turned > 0.5 * kPi / 180.0 || static_cast<double>(i - kept.back()) * road.sample_spacing_m() > 15.0)
      kept.push_back(i);
  }
  kept.push_back(0);  // close the loop
  min_x_ = min_y_ = 1e300;
  max_x_ = max_y_ = -1e300;
  const double half = 0.5 * road.lane_width_m(), line = 0.15;
  // A lateral band [from, to] along the loop.
  const auto strip = [&](double from, double to, float z, Colour c) {
    for (std::size_t k = 0; k + 1 < kept.size(); ++k) {
      const sim::CentreSample& a = road.sample(kept[k]);
      const sim::CentreSample& b = road.sample(kept[k + 1]);
      const auto at = [](const sim::CentreSample& s, double d) {
        return std::array<float, 2>{static_cast<float>(s.x_m - d * s.sin_heading),
                                    static_cast<float>(s.y_m + d * s.cos_heading)};
      };
      const auto a0 = at(a, from), a1 = at(a, to), b0 = at(b, from), b1 = at(b, to);
      const float q[4][3] = {{a0[0], a0[1], z}, {b0[0], b0[1], z}, {b1[0], b1[1], z}, {a1[0], a1[1], z}};
      add_quad(static_, q, {0, 0, 1}, c);
    }
  };
  for (const std::size_t i : kept) {
    const sim::CentreSample& s = road.sample(i);
    min_x_ = std::min(min_x_, s.x_m), max_x_ = std::max(max_x_, s.x_m);
    min_y_ = std::min(min_y_, s.y_m), max_y_ = std::max(max_y_, s.y_m);
  }
  strip(-half - 0.3, half + 0.3, 0.0f, kAsphalt);  // with a narrow shoulder beyond the lines
  strip(half - line, half, 0.01f, kMarking);
  strip(-half, -half + line, 0.01f, kMarking);
  // Dashed centre line: 3 m dashes every 9 m, 1 m pieces.
  for (double s0 = 0.0; s0 + 3.0 < road.length_m(); s0 += 9.0) {
    for (double s = s0; s < s0 + 3.0 - 1e-9; s += 1.0) {
      const sim::CentreSample a = road.at(s), b = road.at(s + 1.0);
      const double w = 0.06;
      const float q[4][3] = {{static_cast<float>(a.x_m + w * a.sin_heading),
                              static_cast<float>(a.y_m - w * a.cos_heading), 0.01f},
                             {static_cast<float>(b.x_m + w * b.sin_heading),
                              static_cast<float>(b.y_m - w * b.cos_heading), 0.01f},
                             {static_cast<float>(b.x_m - w * b.sin_heading),
                              static_cast<float>(b.y_m + w * b.cos_heading), 0.01f},
                             {static_cast<float>(a.x_m - w * a.sin_heading),
                              static_cast<float>(a.y_m + w * a.cos_heading), 0.01f}};
      add_quad(static_, q, {0, 0, 1}, kMarking);
    }
  }
}

void Scene::set_intersection(const sim::IntersectionLayout& layout, double approach_m) {
  static_.clear();
  margin_m_ = 5.0;
  min_x_ = min_y_ = 1e300;
  max_x_ = max_y_ = -1e300;
  for (const auto& r : layout.roads) {
    min_x_ = std::min({min_x_, r.start_x_m, r.end_x_m}), max_x_ = std::max({max_x_, r.start_x_m, r.end_x_m});
    min_y_ = std::min({min_y_, r.start_y_m, r.end_y_m}), max_y_ = std::max({max_y_, r.start_y_m, r.end_y_m});
  }
  // The overview frames where the vehicles meet: their paths from approach_m before the middle points
  // to the exits (the roads and the paths' starts run on beyond the frame).
  // Centred on the crossing (the mean of the middle points), so the HUD in a corner covers an approach.
  if (!layout.paths.empty()) {
    double cx = 0.0, cy = 0.0, half_x = 0.0, half_y = 0.0;
    for (const auto& path : layout.paths) {
      const sim::PathPose middle = path.at(path.middle_s_m());
      cx += middle.x_m / static_cast<double>(layout.paths.size());
      cy += middle.y_m / static_cast<double>(layout.paths.size());
    }
    for (const auto& path : layout.paths) {
      for (double s = std::max(0.0, path.middle_s_m() - approach_m); s <= path.exit_s_m(); s += 1.0) {
        const sim::PathPose p = path.at(s);
        half_x = std::max(half_x, std::abs(p.x_m - cx));
        half_y = std::max(half_y, std::abs(p.y_m - cy));
      }
    }
    min_x_ = cx - half_x, max_x_ = cx + half_x;
    min_y_ = cy - half_y, max_y_ = cy + half_y;
  }
  for (std::size_t pass = 0; pass < 2; ++pass) {  // all asphalt first, then all markings above it
    for (const auto& r : layout.roads) {
      const double dx = r.end_x_m - r.start_x_m, dy = r.end_y_m - r.start_y_m, len = std::hypot(dx, dy);
      if (len <= 0.0) continue;
      const double ux = dx / len, uy = dy / len, nx = -uy, ny = ux;
      const double half = 0.5 * r.lanes * layout.lane_width_m;
      const auto band = [&](double s0, double s1, double d0, double d1, float z, Colour c) {
        const auto p = [&](double s, double d) {
          return std::array<float, 3>{static_cast<float>(r.start_x_m + s * ux + d * nx),
                                      static_cast<float>(r.start_y_m + s * uy + d * ny), z};
        };
        const auto a = p(s0, d0), b = p(s1, d0), c2 = p(s1, d1), d = p(s0, d1);
        const float q[4][3] = {
            {a[0], a[1], a[2]}, {b[0], b[1], b[2]}, {c2[0], c2[1], c2[2]}, {d[0], d[1], d[2]}};
        add_quad(static_, q, {0, 0, 1}, c);
      };
      if (pass == 0) {
        band(0.0, len, -half, half, 0.0f, kAsphalt);
        continue;
      }
      band(0.0, len, half - 0.15, half, 0.01f, kMarking);
      band(0.0, len, -half, -half + 0.15, 0.01f, kMarking);
      for (int lane = 1; lane < r.lanes; ++lane) {  // dashed lane lines
        const double d = -half + lane * layout.lane_width_m;
        for (double s = 0.0; s + 3.0 < len; s += 9.0) band(s, s + 3.0, d - 0.06, d + 0.06, 0.011f, kMarking);
      }
    }
  }
  // Each vehicle's path, 0.3 m wide in its colour, in 0.5 m pieces (the turns are arcs), above the markings.
  for (std::size_t i = 0; i < layout.paths.size(); ++i) {
    const sim::IntersectionPath& path = layout.paths[i];
    const Colour colour = car_colour(i);
    for (double s = 0.0; s < path.exit_s_m(); s += 0.5) {
      const sim::PathPose a = path.at(s), b = path.at(std::min(s + 0.5, path.exit_s_m()));
      const double w = 0.15;
      const float q[4][3] = {{static_cast<float>(a.x_m + w * std::sin(a.heading_rad)),
                              static_cast<float>(a.y_m - w * std::cos(a.heading_rad)), 0.012f},
                             {static_cast<float>(b.x_m + w * std::sin(b.heading_rad)),
                              static_cast<float>(b.y_m - w * std::cos(b.heading_rad)), 0.012f},
                             {static_cast<float>(b.x_m - w * std::sin(b.heading_rad)),
                              static_cast<float>(b.y_m + w * std::cos(b.heading_rad)), 0.012f},
                             {static_cast<float>(a.x_m - w * std::sin(a.heading_rad)),
                              static_cast<float>(a.y_m + w * std::cos(a.heading_rad)), 0.012f}};
      add_quad(static_, q, {0, 0, 1}, colour);
    }
  }
}

void Scene::add_car(std::vector<Vertex>& out, const CarPose& car) const {
  const double c = std::cos(car.yaw_rad), s = std::sin(car.yaw_rad);
  const double cr = std::cos(car.roll_rad), sr = std::sin(car.roll_rad);
  // Car frame (x forward, y left, z up from the ground under the CG), rolled about x, then yawed.
  // A direction of the car frame in the world frame: rolled about x (when `roll`), then yawed.
  const auto rotate = [&](double x, double y, double z, bool roll) {
    const double yy = roll ? cr * y + sr * z : y, zz = roll ? -sr * y + cr * z : z;
    return std::array<double, 3>{c * x - s * yy, s * x + c * yy, zz};
  };
  const auto world = [&](double x, double y, double z, bool roll) {  // a point, the car at the origin
    const std::array<double, 3> r = rotate(x, y, z, roll);
    return std::array<float, 3>{static_cast<float>(car.x_m + r[0]), static_cast<float>(car.y_m + r[1]),
                                static_cast<float>(r[2])};
  };
  const auto normal = [&](double x, double y, double z, bool roll) {
    const std::array<double, 3> r = rotate(x, y, z, roll);
    return std::array<float, 3>{static_cast<float>(r[0]), static_cast<float>(r[1]), static_cast<float>(r[2])};
  };
  // An axis-aligned box in the car frame: centre (x, y, z), half sizes, optionally turned by `turn`
  // about its own vertical axis (the steered wheels).
  const auto box = [&](double x, double y, double z, double hx, double hy, double hz, double turn, bool roll,
                       Colour colour) {
    const double ct = std::cos(turn), st = std::sin(turn);
    const auto corner = [&](int ix, int iy, int iz) {
      const double lx = ix * hx, ly = iy * hy;
      return world(x + ct * lx - st * ly, y + st * lx + ct * ly, z + iz * hz, roll);
    };
    const auto face_normal = [&](double nx, double ny, double nz) {
      return normal(ct * nx - st * ny, st * nx + ct * ny, nz, roll);
    };
    const int faces[6][4][3] = {{{1, -1, -1}, {1, 1, -1}, {1, 1, 1}, {1, -1, 1}},
                                {{-1, 1, -1}, {-1, -1, -1}, {-1, -1, 1}, {-1, 1, 1}},
                                {{1, 1, -1}, {-1, 1, -1}, {-1, 1, 1}, {1, 1, 1}},
                                {{-1, -1, -1}, {1, -1, -1}, {1, -1, 1}, {-1, -1, 1}},
                                {{-1, -1, 1}, {1, -1, 1}, {1, 1, 1}, {-1, 1, 1}},
                                {{-1, 1, -1}, {1, 1, -1}, {1, -1, -1}, {-1, -1, -1}}};
    const double normals[6][3] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
    for (int f = 0; f < 6; ++f) {
      float q[4][3];
      for (int k = 0; k < 4; ++k) {
        const auto p = corner(faces[f][k][0], faces[f][k][1], faces[f][k][2]);
        q[k][0] = p[0], q[k][1] = p[1], q[k][2] = p[2];
      }
      const auto n = face_normal(normals[f][0], normals[f][1], normals[f][2]);
      const float nn[3] = {n[0], n[1], n[2]};
      add_quad(out, q, nn, colour);
    }
  };
  const double lf = vehicle_.cg_to_front_axle_m, lr = vehicle_.cg_to_rear_axle_m;
  const double half_length = 0.5 * vehicle_.body_length_m, half_width = 0.5 * vehicle_.body_width_m;
  const double centre_x = 0.5 * (lf - lr);  // equal overhangs front and rear
  const double radius = vehicle_.wheel_radius_m, half_track = 0.5 * vehicle_.track_width_m;
  box(centre_x, 0.0, 0.62, half_length, half_width, 0.32, 0.0, true, car.colour);                  // body
  box(centre_x - 0.25, 0.0, 1.14, 0.55 * half_length, 0.9 * half_width, 0.22, 0.0, true, kGlass);  // cabin
  for (const double x : {lf, -lr}) {
    for (const double y : {half_track, -half_track}) {
      box(x, y, radius, radius, 0.11, radius, x > 0.0 ? car.steer_rad : 0.0, false, kTyre);
    }
  }
}

const std::uint8_t* Scene::draw(GlContext& context, std::span<const CarPose> cars, Camera camera,
                                std::size_t focus, std::span<const GroundRing> rings) const {
  dynamic_.clear();
  // Rings first (flat, just above the world: drawn in order without the depth test as the world is),
  // then the cars.
  constexpr int kRingSegments = 32;
  for (const GroundRing& ring : rings) {
    const double outer = ring.radius_m, inner = 0.8 * ring.radius_m;
    for (int k = 0; k < kRingSegments; ++k) {
      const double a0 = 2.0 * kPi * k / kRingSegments, a1 = 2.0 * kPi * (k + 1) / kRingSegments;
      const auto p = [&](double r, double a) {
        return std::array<float, 3>{static_cast<float>(ring.x_m + r * std::cos(a)),
                                    static_cast<float>(ring.y_m + r * std::sin(a)), 0.02f};
      };
      const auto q0 = p(inner, a0), q1 = p(outer, a0), q2 = p(outer, a1), q3 = p(inner, a1);
      const float q[4][3] = {{q0[0], q0[1], q0[2]}, {q1[0], q1[1], q1[2]}, {q2[0], q2[1], q2[2]},
                             {q3[0], q3[1], q3[2]}};
      add_quad(dynamic_, q, {0, 0, 1}, ring.colour);
    }
  }
  const std::size_t ring_vertices = dynamic_.size();
  for (const CarPose& car : cars) add_car(dynamic_, car);

  context.begin_frame();
  // The ground is endless: it is the colour the frame is cleared to (as the sun lights a level
  // surface). Drawing it as a quad cost a fifth of the frame; the sky above the horizon, a smaller
  // area, is drawn instead (below).
  const Colour ground = lit(kGround, {0.0f, 0.0f, 1.0f});
  glClearColor(ground.r, ground.g, ground.b, 1.0f);
  glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
  glDisable(GL_LIGHTING);  // the vertices carry their lit colour
  glShadeModel(GL_FLAT);
  const double aspect = static_cast<double>(context.width()) / context.height();
  const double fovy = 50.0 * kPi / 180.0;
  const CarPose followed = focus < cars.size() ? cars[focus] : CarPose{};
  const double c = std::cos(followed.yaw_rad), s = std::sin(followed.yaw_rad);
  Mat4 view{};
  double far_m = 2000.0;
  switch (camera) {
    case Camera::kChase:
      view = look_at({followed.x_m - 11.0 * c, followed.y_m - 11.0 * s, 4.5},
                     {followed.x_m + 10.0 * c, followed.y_m + 10.0 * s, 0.5}, {0, 0, 1});
      break;
    case Camera::kTop:
      view = look_at({followed.x_m, followed.y_m, 40.0}, {followed.x_m, followed.y_m, 0.0}, {c, s, 0});
      break;
    case Camera::kOverview: {
      const double cx = 0.5 * (min_x_ + max_x_), cy = 0.5 * (min_y_ + max_y_);
      const double half_w = 0.5 * (max_x_ - min_x_) + margin_m_, half_h = 0.5 * (max_y_ - min_y_) + margin_m_;
      const double height = std::max(half_h, half_w / aspect) / std::tan(0.5 * fovy);
      far_m = height + 100.0;
      view = look_at({cx, cy, height}, {cx, cy, 0.0}, {0, 1, 0});
      break;
    }
  }
  const Mat4 projection = perspective(fovy, aspect, 0.5, far_m);

  // The sky: everything above the horizon, a screen-wide band drawn first. The cameras never roll,
  // so the horizon (the directions of zero elevation) is a level line at the height of
  // cot(fovy / 2) tan(pitch) in normalized device coordinates, for a view pitched down by `pitch`.
  // Cameras looking straight down see none. Like the flat world below, it is drawn without the
  // depth test, in order.
  glDisable(GL_DEPTH_TEST);
  glEnableClientState(GL_VERTEX_ARRAY);
  glEnableClientState(GL_COLOR_ARRAY);
  const double sin_pitch = view[10];  // minus the view direction's z (look_at's third row is -forward)
  if (sin_pitch < 0.999) {
    const double horizon = sin_pitch / std::sqrt(1.0 - sin_pitch * sin_pitch) / std::tan(0.5 * fovy);
    if (horizon < 1.0) {
      const auto h = static_cast<float>(std::max(-1.0, horizon));
      const Vertex band[6] = {{-1, h, 0, kSky.r, kSky.g, kSky.b}, {1, h, 0, kSky.r, kSky.g, kSky.b},
                              {1, 1, 0, kSky.r, kSky.g, kSky.b},  {-1, h, 0, kSky.r, kSky.g, kSky.b},
                              {1, 1, 0, kSky.r, kSky.g, kSky.b},  {-1, 1, 0, kSky.r, kSky.g, kSky.b}};
      glMatrixMode(GL_PROJECTION);
      glLoadIdentity();
      glMatrixMode(GL_MODELVIEW);
      glLoadIdentity();
      glVertexPointer(3, GL_FLOAT, sizeof(Vertex), &band[0].x);
      glColorPointer(3, GL_FLOAT, sizeof(Vertex), &band[0].r);
      glDrawArrays(GL_TRIANGLES, 0, 6);
    }
  }
  glMatrixMode(GL_PROJECTION);
  glLoadMatrixd(projection.data());
  glMatrixMode(GL_MODELVIEW);
  glLoadMatrixd(view.data());

  // The static world lives in a vertex buffer of the context (uploaded once); the cars are sent
  // from client memory every frame (a few hundred vertices).
  if (uploaded_to_ != context.id() || uploaded_count_ != static_.size()) {
    if (!static_buffer_ || uploaded_to_ != context.id()) glGenBuffers(1, &static_buffer_);
    glBindBuffer(GL_ARRAY_BUFFER, static_buffer_);
    glBufferData(GL_ARRAY_BUFFER, static_cast<GLsizeiptr>(static_.size() * sizeof(Vertex)), static_.data(),
                 GL_STATIC_DRAW);
    uploaded_to_ = context.id();
    uploaded_count_ = static_.size();
  }
  glBindBuffer(GL_ARRAY_BUFFER, static_buffer_);
  glVertexPointer(3, GL_FLOAT, sizeof(Vertex), reinterpret_cast<const void*>(offsetof(Vertex, x)));
  glColorPointer(3, GL_FLOAT, sizeof(Vertex), reinterpret_cast<const void*>(offsetof(Vertex, r)));
  // The flat world (asphalt and markings, all within 0.011 m of z = 0) is stored bottom layer first
  // and drawn in that order without the depth test: no fighting between coplanar layers, and no
  // depth reads or writes over most of the frame. Only the cars use the depth buffer; the world
  // lies beneath them and never hides them.
  glDrawArrays(GL_TRIANGLES, 0, static_cast<GLsizei>(static_.size()));
  glBindBuffer(GL_ARRAY_BUFFER, 0);
  if (!dynamic_.empty()) {
    glVertexPointer(3, GL_FLOAT, sizeof(Vertex), &dynamic_.front().x);
    glColorPointer(3, GL_FLOAT, sizeof(Vertex), &dynamic_.front().r);
    if (ring_vertices > 0) glDrawArrays(GL_TRIANGLES, 0, static_cast<GLsizei>(ring_vertices));
    glEnable(GL_DEPTH_TEST);
    glDrawArrays(GL_TRIANGLES, static_cast<GLint>(ring_vertices),
                 static_cast<GLsizei>(dynamic_.size() - ring_vertices));
  } else {
    glEnable(GL_DEPTH_TEST);
  }
  glDisableClientState(GL_VERTEX_ARRAY);
  glDisableClientState(GL_COLOR_ARRAY);
  return context.finish_frame();
}

}  // namespace kerb::render
