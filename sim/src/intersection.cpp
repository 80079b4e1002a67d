// The intersection task: layout loading, path geometry, oriented-rectangle collisions, the
// environment and the reservation baseline (see intersection.hpp and assets/intersections/README.md;
// the evaluation of policies on it is kerb/studies/intersection_evaluation.hpp).
#include "kerb/sim/intersection.hpp"

#include "kerb/sim/keys.hpp"

#include <fmt/format.h>
#include <toml++/toml.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <limits>
#include <numbers>
#include <sstream>
#include <string_view>
#include <utility>

#include "kerb/sim/fast_math.hpp"
#include "kerb/sim/rng.hpp"

namespace kerb::sim {
namespace {

constexpr double kDegToRad = std::numbers::pi / 180.0;
constexpr int kMaxStartAttempts = 1000;  // random starts drawn before falling back to the farthest one

// ---------------------------------------------------------------------------------------------
// Layout file parsing.

/// Reads one layout file; every error names the file, the line, the field and the reason.
class LayoutReader {
 public:
  explicit LayoutReader(std::string source) : source_(std::move(source)) {}

  [[noreturn]] void fail(const toml::node* node, const std::string& field, const std::string& reason) const {
    if (node != nullptr && node->source().begin.line > 0) {
      throw IntersectionLayoutError(fmt::format("intersection layout '{}', line {}: {}: {}", source_,
                                                node->source().begin.line, field, reason));
    }
    throw IntersectionLayoutError(fmt::format("intersection layout '{}': {}: {}", source_, field, reason));
  }

  /// Rejects keys of `table` not in `known`.
  void check_keys(const toml::table& table, std::initializer_list<std::string_view> known,
                  const std::string& where) const {
    for (auto&& [key, node] : table) {
      if (std::find(known.begin(), known.end(), key.str()) == known.end()) {
        fail(&node, where.empty() ? std::string(key.str()) : where + ": " + std::string(key.str()),
             fmt::format("unknown key (expected one of: {})", fmt::join(known, ", ")));
      }
    }
  }

  double number(const toml::table& table, std::string_view key, const std::string& where,
                const toml::node* parent) const {
    const toml::node* node = table.get(key);
    const std::string field = where.empty() ? std::string(key) : where + ": " + std::string(key);
    if (node == nullptr) fail(parent, field, "missing key");
    double value = 0.0;
    if (const auto d = node->value_exact<double>()) {
      value = *d;
    } else if (const auto i = node->value_exact<std::int64_t>()) {
      value = static_cast<double>(*i);
    } else {
      fail(node, field, "expected a number");
    }
    if (!std::isfinite(value)) fail(node, field, fmt::format("must be finite (got {})", value));
    return value;
  }

  std::string string(const toml::table& table, std::string_view key, const std::string& where,
                     const toml::node* parent) const {
    const toml::node* node = table.get(key);
    const std::string field = where.empty() ? std::string(key) : where + ": " + std::string(key);
    if (node == nullptr) fail(parent, field, "missing key");
    const auto s = node->value_exact<std::string>();
    if (!s) fail(node, field, "expected a string");
    return *s;
  }

  const std::string& source() const { return source_; }

 private:
  std::string source_;
};

IntersectionRoad read_road(const LayoutReader& r, const toml::table& t, std::size_t index) {
  const std::string where = fmt::format("road {}", index + 1);
  r.check_keys(t, {"name", "start_x_m", "start_y_m", "end_x_m", "end_y_m", "lanes"}, where);
  IntersectionRoad road;
  road.name = r.string(t, "name", where, &t);
  road.start_x_m = r.number(t, "start_x_m", where, &t);
  road.start_y_m = r.number(t, "start_y_m", where, &t);
  road.end_x_m = r.number(t, "end_x_m", where, &t);
  road.end_y_m = r.number(t, "end_y_m", where, &t);
  const double lanes = r.number(t, "lanes", where, &t);
  if (lanes < 1.0 || lanes > 16.0 || lanes != std::floor(lanes)) {
    r.fail(t.get("lanes"), where + ": lanes",
           fmt::format("must be a whole number in [1, 16] (got {})", lanes));
  }
  road.lanes = static_cast<int>(lanes);
  if (std::hypot(road.end_x_m - road.start_x_m, road.end_y_m - road.start_y_m) <= 0.0) {
    r.fail(&t, where, "a road of zero length (its start and end coincide)");
  }
  return road;
}

IntersectionPath read_path(const LayoutReader& r, const toml::table& t, std::size_t index) {
  std::string where = fmt::format("path {}", index + 1);
  r.check_keys(t,
               {"name", "start_x_m", "start_y_m", "start_heading_deg", "segments", "middle_s_m", "exit_s_m"},
               where);
  const std::string name = r.string(t, "name", where, &t);
  where += fmt::format(" ('{}')", name);
  PathPose start;
  start.x_m = r.number(t, "start_x_m", where, &t);
  start.y_m = r.number(t, "start_y_m", where, &t);
  start.heading_rad = kDegToRad * r.number(t, "start_heading_deg", where, &t);

  const toml::node* segments_node = t.get("segments");
  if (segments_node == nullptr) r.fail(&t, where + ": segments", "missing key");
  const toml::array* segments_array = segments_node->as_array();
  if (segments_array == nullptr) r.fail(segments_node, where + ": segments", "expected an array of tables");
  if (segments_array->empty())
    r.fail(segments_node, where + ": segments", "a path of zero length (no segments)");
  std::vector<PathSegment> segments;
  for (std::size_t k = 0; k < segments_array->size(); ++k) {
    const toml::node& node = *segments_array->get(k);
    const std::string seg_where = fmt::format("{}: segment {}", where, k + 1);
    const toml::table* seg = node.as_table();
    if (seg == nullptr) r.fail(&node, seg_where, "expected a table { kind = ..., ... }");
    const std::string kind = r.string(*seg, "kind", seg_where, &node);
    PathSegment s;
    if (kind == "straight") {
      r.check_keys(*seg, {"kind", "length_m"}, seg_where);
      s.length_m = r.number(*seg, "length_m", seg_where, &node);
      if (s.length_m <= 0.0) {
        r.fail(seg->get("length_m"), seg_where + ": length_m",
               fmt::format("must be > 0 m (got {}): a segment of zero length", s.length_m));
      }
    } else if (kind == "arc") {
      r.check_keys(*seg, {"kind", "radius_m", "angle_deg"}, seg_where);
      const double radius = r.number(*seg, "radius_m", seg_where, &node);
      const double angle_deg = r.number(*seg, "angle_deg", seg_where, &node);
      if (radius <= 0.0)
        r.fail(seg->get("radius_m"), seg_where + ": radius_m", fmt::format("must be > 0 m (got {})", radius));
      if (angle_deg == 0.0 || std::abs(angle_deg) > 360.0) {
        r.fail(seg->get("angle_deg"), seg_where + ": angle_deg",
               fmt::format("must be non-zero and within [-360, 360] degrees (got {})", angle_deg));
      }
      s.length_m = radius * std::abs(angle_deg) * kDegToRad;
      s.curvature_1pm = (angle_deg > 0.0 ? 1.0 : -1.0) / radius;
    } else {
      r.fail(seg->get("kind"), seg_where + ": kind", fmt::format("'{}' is not one of: straight, arc", kind));
    }
    segments.push_back(s);
  }
  double length = 0.0;
  for (const auto& s : segments) length += s.length_m;
  const double middle = r.number(t, "middle_s_m", where, &t);
  if (!(middle > 0.0 && middle < length)) {
    r.fail(
        t.get("middle_s_m"), where + ": middle_s_m",
        fmt::format("the middle point {} m is outside the path (must be in (0, {:.6g}) m)", middle, length));
  }
  const double exit = r.number(t, "exit_s_m", where, &t);
  if (!(exit > middle && exit <= length)) {
    r.fail(t.get("exit_s_m"), where + ": exit_s_m",
           fmt::format("the exit {} m must lie after the middle point ({} m) and on the path (<= {:.6g} m)",
                       exit, middle, length));
  }
  return IntersectionPath(name, start, std::move(segments), middle, exit);
}

// ---------------------------------------------------------------------------------------------
// Motion helpers.

/// Stable root of a/2 t^2 + v0 t = d for t >= 0 (v0 > 0, v0^2 + 2 a d >= 0).
double time_at_constant_accel(double d, double v0, double a) {
  const double disc = std::max(0.0, v0 * v0 + 2.0 * a * d);
  return 2.0 * d / (v0 + std::sqrt(disc));
}

template <class T>
void require(bool ok, const char* field, T value, const char* reason) {
  if (!ok) throw ConfigError(fmt::format("env.{}: {} (got {})", field, reason, value));
}

OrientedRect rect_at(const PathPose& p, double half_length, double half_width) {
  return OrientedRect{p.x_m, p.y_m, p.cos_heading, p.sin_heading, half_length, half_width};
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Paths.

IntersectionPath::IntersectionPath(std::string name, const PathPose& start, std::vector<PathSegment> segments,
                                   double middle_s_m, double exit_s_m)
    : name_(std::move(name)), segments_(std::move(segments)), middle_s_m_(middle_s_m), exit_s_m_(exit_s_m) {
  PathPose pose = start;
  pose.cos_heading = std::cos(pose.heading_rad);
  pose.sin_heading = std::sin(pose.heading_rad);
  double s0 = 0.0;
  for (auto& seg : segments_) {
    seg.s0_m = s0;
    seg.start = pose;
    s0 += seg.length_m;
    // The end pose, from the start pose (not accumulated along samples: exact up to rounding).
    if (seg.curvature_1pm == 0.0) {
      pose.x_m += seg.length_m * pose.cos_heading;
      pose.y_m += seg.length_m * pose.sin_heading;
    } else {
      const double turn = seg.curvature_1pm * seg.length_m;
      const double r = 1.0 / seg.curvature_1pm;
      const double h1 = pose.heading_rad + turn;
      const double c1 = std::cos(h1), s1 = std::sin(h1);
      // centre = p + r n, n = (-sin h, cos h); end = centre + r (sin h1, -cos h1)
      pose.x_m += r * (s1 - pose.sin_heading);
      pose.y_m += r * (pose.cos_heading - c1);
      pose.heading_rad = h1;
      pose.cos_heading = c1;
      pose.sin_heading = s1;
    }
  }
  length_m_ = s0;
}

PathPose IntersectionPath::at(double s_m) const {
  // The segment holding s (few segments: a linear scan); beyond the ends, the end segments'
  // tangents (a straight extension of the first or last pose).
  std::size_t k = 0;
  while (k + 1 < segments_.size() && s_m >= segments_[k + 1].s0_m) ++k;
  const PathSegment& seg = segments_[k];
  double u = s_m - seg.s0_m;
  const PathPose& p0 = seg.start;
  if (seg.curvature_1pm == 0.0 || u < 0.0) {
    PathPose p = p0;
    p.x_m += u * p0.cos_heading;
    p.y_m += u * p0.sin_heading;
    return p;
  }
  if (u > seg.length_m) {  // past the end of a final arc: its end pose, then straight on
    const PathPose end = at(seg.s0_m + seg.length_m);
    PathPose p = end;
    u -= seg.length_m;
    p.x_m += u * end.cos_heading;
    p.y_m += u * end.sin_heading;
    return p;
  }
  const double phi = seg.curvature_1pm * u;  // heading change along the arc, |phi| <= 2 pi
  double sp, cp;
  fast_sincos(phi, sp, cp);
  const double r = 1.0 / seg.curvature_1pm;
  PathPose p;
  p.cos_heading = p0.cos_heading * cp - p0.sin_heading * sp;
  p.sin_heading = p0.sin_heading * cp + p0.cos_heading * sp;
  p.heading_rad = p0.heading_rad + phi;
  p.x_m = p0.x_m + r * (p.sin_heading - p0.sin_heading);
  p.y_m = p0.y_m + r * (p0.cos_heading - p.cos_heading);
  return p;
}

IntersectionLayout load_intersection_layout(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    throw IntersectionLayoutError(fmt::format("intersection layout '{}': cannot open: no such file", path));
  }
  if (!std::filesystem::is_regular_file(path, ec)) {
    throw IntersectionLayoutError(
        fmt::format("intersection layout '{}': cannot open: not a regular file", path));
  }
  std::ifstream in(path);
  if (!in)
    throw IntersectionLayoutError(fmt::format("intersection layout '{}': cannot open for reading", path));
  std::stringstream text;
  text << in.rdbuf();
  toml::table table;
  try {
    table = toml::parse(text.str(), path);
  } catch (const toml::parse_error& e) {
    throw IntersectionLayoutError(fmt::format("intersection layout '{}', line {}, column {}: {}", path,
                                              e.source().begin.line, e.source().begin.column,
                                              e.description()));
  }
  const LayoutReader r(path);
  r.check_keys(table, {"schema_version", "name", "lane_width_m", "road", "path"}, "");
  IntersectionLayout layout;
  layout.source = path;
  if (const toml::node* v = table.get("schema_version")) {
    const auto version = v->value_exact<std::int64_t>();
    if (!version || *version != 1) r.fail(v, "schema_version", "must be 1 (the format this kerb reads)");
  }
  layout.name = table.contains("name") ? r.string(table, "name", "", nullptr) : "";
  layout.lane_width_m = r.number(table, "lane_width_m", "", nullptr);
  if (layout.lane_width_m <= 0.0) {
    r.fail(table.get("lane_width_m"), "lane_width_m",
           fmt::format("must be > 0 m (got {})", layout.lane_width_m));
  }
  auto tables = [&](std::string_view key) {
    std::vector<const toml::table*> out;
    const toml::node* node = table.get(key);
    if (node == nullptr) return out;
    const toml::array* array = node->as_array();
    if (array == nullptr)
      r.fail(node, std::string(key), "expected an array of tables ([[" + std::string(key) + "]])");
    for (std::size_t i = 0; i < array->size(); ++i) {
      const toml::table* t = array->get(i)->as_table();
      if (t == nullptr) r.fail(array->get(i), fmt::format("{} {}", key, i + 1), "expected a table");
      out.push_back(t);
    }
    return out;
  };
  const auto roads = tables("road");
  for (std::size_t i = 0; i < roads.size(); ++i) layout.roads.push_back(read_road(r, *roads[i], i));
  const auto paths = tables("path");
  if (paths.empty()) r.fail(nullptr, "path", "missing: the layout needs at least one [[path]]");
  for (std::size_t i = 0; i < paths.size(); ++i) layout.paths.push_back(read_path(r, *paths[i], i));
  return layout;
}

// ---------------------------------------------------------------------------------------------
// Collisions.

bool rectangles_overlap(const OrientedRect& a, const OrientedRect& b) {
  const double dx = b.x_m - a.x_m, dy = b.y_m - a.y_m;
  // |cos| and |sin| of the angle between the two long axes.
  const double c = std::abs(a.cos_heading * b.cos_heading + a.sin_heading * b.sin_heading);
  const double s = std::abs(a.sin_heading * b.cos_heading - a.cos_heading * b.sin_heading);
  // On each of the four edge normals, the centres' separation against the sum of the projected radii.
  if (std::abs(dx * a.cos_heading + dy * a.sin_heading) >
      a.half_length_m + b.half_length_m * c + b.half_width_m * s)
    return false;
  if (std::abs(-dx * a.sin_heading + dy * a.cos_heading) >
      a.half_width_m + b.half_length_m * s + b.half_width_m * c)
    return false;
  if (std::abs(dx * b.cos_heading + dy * b.sin_heading) >
      b.half_length_m + a.half_length_m * c + a.half_width_m * s)
    return false;
  if (std::abs(-dx * b.sin_heading + dy * b.cos_heading) >
      b.half_width_m + a.half_length_m * s + a.half_width_m * c)
    return false;
  return true;
}

std::vector<ConflictZone> find_conflict_zones(const IntersectionLayout& layout, double vehicle_length_m,
                                              double vehicle_width_m, double resolution_m) {
  if (!(resolution_m > 0.0)) throw std::invalid_argument("find_conflict_zones: resolution must be > 0");
  const double hl = 0.5 * vehicle_length_m, hw = 0.5 * vehicle_width_m;
  const double reach2 = 4.0 * (hl * hl + hw * hw);  // (sum of the circumscribed radii)^2
  std::vector<std::vector<PathPose>> poses(layout.paths.size());
  for (std::size_t i = 0; i < layout.paths.size(); ++i) {
    const auto n = static_cast<std::size_t>(layout.paths[i].exit_s_m() / resolution_m) + 1;
    for (std::size_t k = 0; k <= n; ++k) {
      poses[i].push_back(
          layout.paths[i].at(std::min(static_cast<double>(k) * resolution_m, layout.paths[i].exit_s_m())));
    }
  }
  std::vector<ConflictZone> zones;
  for (std::size_t a = 0; a < layout.paths.size(); ++a) {
    for (std::size_t b = a + 1; b < layout.paths.size(); ++b) {
      ConflictZone z;
      z.path_a = a;
      z.path_b = b;
      double amin = std::numeric_limits<double>::infinity(), amax = -amin, bmin = amin, bmax = -amin;
      for (std::size_t i = 0; i < poses[a].size(); ++i) {
        for (std::size_t j = 0; j < poses[b].size(); ++j) {
          const PathPose &pa = poses[a][i], &pb = poses[b][j];
          const double dx = pa.x_m - pb.x_m, dy = pa.y_m - pb.y_m;
          if (dx * dx + dy * dy > reach2) continue;
          if (!rectangles_overlap(rect_at(pa, hl, hw), rect_at(pb, hl, hw))) continue;
          const double sa = std::min(static_cast<double>(i) * resolution_m, layout.paths[a].exit_s_m());
          const double sb = std::min(static_cast<double>(j) * resolution_m, layout.paths[b].exit_s_m());
          amin = std::min(amin, sa);
          amax = std::max(amax, sa);
          bmin = std::min(bmin, sb);
          bmax = std::max(bmax, sb);
          z.exists = true;
        }
      }
      if (z.exists) {
        z.a_enter_s_m = amin - resolution_m;
        z.a_leave_s_m = amax + resolution_m;
        z.b_enter_s_m = bmin - resolution_m;
        z.b_leave_s_m = bmax + resolution_m;
      }
      zones.push_back(z);
    }
  }
  return zones;
}

// ---------------------------------------------------------------------------------------------
// Motion.

double clamped_advance_m(double v0, double a, double t, double v_min, double v_max, double& v_end) {
  v0 = std::clamp(v0, v_min, v_max);
  if (a > 0.0 && v0 < v_max) {
    const double t_sat = (v_max - v0) / a;  // time to reach the upper bound
    if (t_sat < t) {
      v_end = v_max;
      return v0 * t_sat + 0.5 * a * t_sat * t_sat + v_max * (t - t_sat);
    }
  } else if (a < 0.0 && v0 > v_min) {
    const double t_sat = (v0 - v_min) / -a;
    if (t_sat < t) {
      v_end = v_min;
      return v0 * t_sat + 0.5 * a * t_sat * t_sat + v_min * (t - t_sat);
    }
  } else {
    v_end = v0;  // at a bound and pushed against it, or a = 0
    return v0 * t;
  }
  v_end = std::clamp(v0 + a * t, v_min, v_max);
  return v0 * t + 0.5 * a * t * t;
}

double clamped_time_to_cover_s(double d, double v0, double a, double v_min, double v_max) {
  if (d <= 0.0) return 0.0;
  v0 = std::clamp(v0, v_min, v_max);
  if (a > 0.0 && v0 < v_max) {
    const double t_sat = (v_max - v0) / a;
    const double d_sat = v0 * t_sat + 0.5 * a * t_sat * t_sat;
    return d <= d_sat ? time_at_constant_accel(d, v0, a) : t_sat + (d - d_sat) / v_max;
  }
  if (a < 0.0 && v0 > v_min) {
    const double t_sat = (v0 - v_min) / -a;
    const double d_sat = v0 * t_sat + 0.5 * a * t_sat * t_sat;
    return d <= d_sat ? time_at_constant_accel(d, v0, a) : t_sat + (d - d_sat) / v_min;
  }
  return d / v0;
}

// ---------------------------------------------------------------------------------------------
// Configuration.

const KeyTable<IntersectionConfig>& intersection_keys() {
  using C = IntersectionConfig;
  constexpr double kBig = 1e6;
  static const KeyTable<C> keys =
      KeyTable<C>()
          .real("env.control_period_s", &C::control_period_s, 1e-3, 1.0, "s",
                "time per step (paper: unstated; the lab's usual 0.1 s)")
          .integer("env.max_episode_steps", &C::max_episode_steps, 1, 100000000, "steps", "time limit of an episode")
          .integer("env.action_repeat", &C::action_repeat, 1, 1000, "steps",
                   "steps per policy decision: step() holds its action this long")
          .real("env.speed_min_mps", &C::speed_min_mps, 1e-3, 100.0, "m/s",
                "speeds are clamped to [speed_min, speed_max]: cars slow, never stop (paper: 6)")
          .real("env.speed_max_mps", &C::speed_max_mps, 1e-3, 100.0, "m/s", "upper speed bound (paper: 14)")
          .real("env.accel_limit_mps2", &C::accel_limit_mps2, 1e-3, 100.0, "m/s^2",
                "actions are clipped to +-this (paper: 3)")
          .real("env.start_distance_min_m", &C::start_distance_min_m, -kBig, kBig, "m",
                "start l before the middle point uniform in [min, max]")
          .real("env.start_distance_max_m", &C::start_distance_max_m, -kBig, kBig, "m", "upper end of the start distance")
          .real("env.start_speed_min_mps", &C::start_speed_min_mps, 1e-3, 100.0, "m/s", "start speed uniform in [min, max]")
          .real("env.start_speed_max_mps", &C::start_speed_max_mps, 1e-3, 100.0, "m/s", "upper end of the start speed")
          .real("env.vehicle_length_m", &C::vehicle_length_m, 0.1, 100.0, "m",
                "body length (a rectangle centred on the path point)")
          .real("env.vehicle_width_m", &C::vehicle_width_m, 0.1, 100.0, "m", "body width")
          .real("env.reward_per_pass", &C::reward_per_pass, -kBig, kBig, "",
                "reward for each vehicle passing its exit (paper: 10)")
          .real("env.reward_per_step", &C::reward_per_step, -kBig, kBig, "", "reward of every step (paper: -1)")
          .real("env.reward_success", &C::reward_success, -kBig, kBig, "",
                "extra reward when all vehicles have passed (paper: 10)")
          .real("env.collision_risk", &C::collision_risk, 0.0, kBig, "risk units",
                "risk of a collision step, which ends the episode (paper: 50)")
          .integer("env.collision_checks_per_step", &C::collision_checks_per_step, 1, 1000, "",
                   "bodies are tested for overlap at this many equally spaced times of each step")
          .real("env.near_miss_margin_m", &C::near_miss_margin_m, 0.0, 100.0, "m",
                "a near miss: bodies grown by this on every side overlap (0: none)")
          .real("env.near_miss_risk", &C::near_miss_risk, 0.0, kBig, "risk units",
                "risk of each step that ends in a near miss without a collision")
          .real("env.observation_distance_scale_m", &C::observation_distance_scale_m, 1e-3, kBig, "m",
                "observation l_i / this")
          .real("env.observation_speed_offset_mps", &C::observation_speed_offset_mps, -kBig, kBig, "m/s",
                "observation (v_i - offset) / scale")
          .real("env.observation_speed_scale_mps", &C::observation_speed_scale_mps, 1e-3, kBig, "m/s",
                "see env.observation_speed_offset_mps")
          .real("env.observation_conflict_gap_scale_s", &C::observation_conflict_gap_scale_s, 0.0, kBig, "s",
                "> 0: each conflict zone's two gaps at constant speeds are observed in units of this (0: not)");
  return keys;
}

const KeyTable<LayoutSource>& layout_keys() {
  static const KeyTable<LayoutSource> keys = KeyTable<LayoutSource>().path(
      "env.layout", &LayoutSource::path, "assets/intersections/crossing.toml",
      "the crossing and the three vehicles' paths (assets/intersections/README.md)");
  return keys;
}

void validate(const IntersectionConfig& c) {
  intersection_keys().check<ConfigError>(c);
  // Relations between keys (each key's own bounds are its declaration's).
  require(c.speed_max_mps >= c.speed_min_mps, "speed_max_mps", c.speed_max_mps, "must be >= speed_min_mps");
  require(c.start_distance_max_m >= c.start_distance_min_m, "start_distance_max_m", c.start_distance_max_m,
          "must be >= start_distance_min_m");
  require(c.start_speed_min_mps >= c.speed_min_mps, "start_speed_min_mps", c.start_speed_min_mps,
          "must be >= speed_min_mps");
  require(c.start_speed_max_mps >= c.start_speed_min_mps && c.start_speed_max_mps <= c.speed_max_mps,
          "start_speed_max_mps", c.start_speed_max_mps, "must be in [start_speed_min_mps, speed_max_mps]");
  require(c.near_miss_risk == 0.0 || c.near_miss_margin_m > 0.0, "near_miss_risk", c.near_miss_risk,
          "needs near_miss_margin_m > 0 (with no margin no step is a near miss)");
}

IntersectionSetup load_intersection(Config& cfg) {
  IntersectionSetup setup;
  IntersectionConfig& e = setup.env;
  intersection_keys().read(cfg, e);
  validate(e);
  LayoutSource layout;
  layout_keys().read(cfg, layout);
  setup.layout = std::make_shared<const IntersectionLayout>(load_intersection_layout(layout.path));
  // The layout-dependent checks (three paths, starts on the paths and apart) name the keys too.
  IntersectionEnv check(setup);
  (void)check;
  return setup;
}

// ---------------------------------------------------------------------------------------------
// The environment.

IntersectionEnv::IntersectionEnv(std::shared_ptr<const IntersectionLayout> layout,
                                 const IntersectionConfig& config)
    : layout_(std::move(layout)), config_((validate(config), config)) {
  if (!layout_) throw ConfigError("intersection: no layout");
  if (layout_->paths.size() != kIntersectionVehicles) {
    throw ConfigError(fmt::format("env.layout: '{}' has {} paths; the intersection task needs exactly {}",
                                  layout_->source, layout_->paths.size(), kIntersectionVehicles));
  }
  for (const auto& p : layout_->paths) {
    if (config_.start_distance_max_m > p.middle_s_m()) {
      throw ConfigError(fmt::format(
          "env.start_distance_max_m: {} m starts before the beginning of path '{}' (its middle point is {} m "
          "from its start)",
          config_.start_distance_max_m, p.name(), p.middle_s_m()));
    }
    if (config_.start_distance_min_m <= p.middle_s_m() - p.exit_s_m()) {
      throw ConfigError(fmt::format(
          "env.start_distance_min_m: {} m starts at or past the exit of path '{}' (l = {} m there)",
          config_.start_distance_min_m, p.name(), p.middle_s_m() - p.exit_s_m()));
    }
  }
  spec_.name = "intersection";
  const double ls = config_.observation_distance_scale_m, vo = config_.observation_speed_offset_mps,
               vs = config_.observation_speed_scale_mps;
  for (std::size_t i = 1; i <= kIntersectionVehicles; ++i) {
    spec_.observation_names.push_back(fmt::format("l_{}_m_over_{:g}", i, ls));
    spec_.observation_names.push_back(fmt::format("v_{}_mps_minus_{:g}_over_{:g}", i, vo, vs));
    spec_.action_names.push_back(fmt::format("a_{}_mps2", i));
    spec_.action_low.push_back(-config_.accel_limit_mps2);
    spec_.action_high.push_back(config_.accel_limit_mps2);
  }
  if (config_.observation_conflict_gap_scale_s > 0.0) {
    for (const ConflictZone& z : find_conflict_zones(*layout_, config_.vehicle_length_m, config_.vehicle_width_m)) {
      if (!z.exists) continue;
      gap_zones_.push_back(z);
      const std::size_t a = z.path_a + 1, b = z.path_b + 1;
      const double ts = config_.observation_conflict_gap_scale_s;
      spec_.observation_names.push_back(fmt::format("gap_{}_then_{}_s_over_{:g}", a, b, ts));
      spec_.observation_names.push_back(fmt::format("gap_{}_then_{}_s_over_{:g}", b, a, ts));
    }
  }
  observation_dim_ = spec_.observation_names.size();
  spec_.risk_names = {"collision"};
  spec_.metric_names = {"collision", "success", "vehicles_passed"};
  // One env step is one policy decision: action_repeat control periods.
  spec_.max_episode_steps = (config_.max_episode_steps + config_.action_repeat - 1) / config_.action_repeat;
  spec_.control_period_s = config_.control_period_s * config_.action_repeat;
  // The fallback start (every vehicle at the largest distance) must be free of overlaps.
  std::array<double, kIntersectionVehicles> s{};
  for (std::size_t i = 0; i < kIntersectionVehicles; ++i) {
    s[i] = layout_->paths[i].middle_s_m() - config_.start_distance_max_m;
  }
  int a = -1, b = -1;
  if (bodies_overlap(s, {true, true, true}, a, b)) {
    throw ConfigError(
        fmt::format("env.start_distance_max_m: vehicles {} and {} overlap when both start {} m before their "
                    "middle points",
                    a + 1, b + 1, config_.start_distance_max_m));
  }
  state_.s_m = s;
  state_.speed_mps.fill(config_.start_speed_min_mps);
}

OrientedRect IntersectionEnv::body(std::size_t i) const {
  return rect_at(pose(i), 0.5 * config_.vehicle_length_m, 0.5 * config_.vehicle_width_m);
}

bool IntersectionEnv::bodies_overlap(const std::array<double, kIntersectionVehicles>& s_m,
                                     const std::array<bool, kIntersectionVehicles>& present, int& a,
                                     int& b, double margin_m) const {
  const double hl = 0.5 * config_.vehicle_length_m + margin_m, hw = 0.5 * config_.vehicle_width_m + margin_m;
  const double reach2 = 4.0 * (hl * hl + hw * hw);  // beyond this centre distance they cannot touch
  std::array<PathPose, kIntersectionVehicles> p;
  for (std::size_t i = 0; i < kIntersectionVehicles; ++i) {
    if (present[i]) p[i] = layout_->paths[i].at(s_m[i]);
  }
  for (std::size_t i = 0; i < kIntersectionVehicles; ++i) {
    if (!present[i]) continue;
    for (std::size_t j = i + 1; j < kIntersectionVehicles; ++j) {
      if (!present[j]) continue;
      const double dx = p[i].x_m - p[j].x_m, dy = p[i].y_m - p[j].y_m;
      if (dx * dx + dy * dy > reach2) continue;
      if (rectangles_overlap(rect_at(p[i], hl, hw), rect_at(p[j], hl, hw))) {
        a = static_cast<int>(i);
        b = static_cast<int>(j);
        return true;
      }
    }
  }
  return false;
}

void IntersectionEnv::reset(std::uint64_t seed, std::span<double> observation) {
  if (observation.size() != observation_dim_) {
    throw std::invalid_argument(fmt::format("intersection reset: observation buffer of size {}, expected {}",
                                            observation.size(), observation_dim_));
  }
  Rng rng(seed);
  std::array<double, kIntersectionVehicles> l{}, v{}, s{};
  bool found = false;
  for (int attempt = 0; attempt < kMaxStartAttempts && !found; ++attempt) {
    for (std::size_t i = 0; i < kIntersectionVehicles; ++i) {
      l[i] = rng.uniform(config_.start_distance_min_m, config_.start_distance_max_m);
      v[i] = rng.uniform(config_.start_speed_min_mps, config_.start_speed_max_mps);
      s[i] = layout_->paths[i].middle_s_m() - l[i];
    }
    int a = -1, b = -1;
    found = !bodies_overlap(s, {true, true, true}, a, b);
  }
  if (!found) l.fill(config_.start_distance_max_m);  // checked free of overlaps at construction
  reset_to(l, v, observation);
}

void IntersectionEnv::reset_to(const std::array<double, kIntersectionVehicles>& distance_to_middle_m,
                               const std::array<double, kIntersectionVehicles>& speed_mps,
                               std::span<double> observation) {
  if (!observation.empty() && observation.size() != observation_dim_) {
    throw std::invalid_argument(fmt::format("intersection reset: observation buffer of size {}, expected {}",
                                            observation.size(), observation_dim_));
  }
  std::array<double, kIntersectionVehicles> s{};
  for (std::size_t i = 0; i < kIntersectionVehicles; ++i) {
    const IntersectionPath& p = layout_->paths[i];
    const double l = distance_to_middle_m[i], v = speed_mps[i];
    if (!std::isfinite(l) || !std::isfinite(v)) {
      throw std::invalid_argument(
          fmt::format("intersection reset_to: vehicle {}: non-finite start (l {} m, v {} m/s)", i + 1, l, v));
    }
    s[i] = p.middle_s_m() - l;
    if (s[i] < 0.0 || s[i] > p.exit_s_m()) {
      throw std::invalid_argument(fmt::format(
          "intersection reset_to: vehicle {}: l = {} m is off path '{}' or past its exit (l in [{}, {}] m)",
          i + 1, l, p.name(), p.middle_s_m() - p.exit_s_m(), p.middle_s_m()));
    }
    if (v < config_.speed_min_mps || v > config_.speed_max_mps) {
      throw std::invalid_argument(
          fmt::format("intersection reset_to: vehicle {}: speed {} m/s outside [{}, {}]", i + 1, v,
                      config_.speed_min_mps, config_.speed_max_mps));
    }
  }
  int a = -1, b = -1;
  if (bodies_overlap(s, {true, true, true}, a, b)) {
    throw std::invalid_argument(
        fmt::format("intersection reset_to: vehicles {} and {} overlap at the start", a + 1, b + 1));
  }
  state_.s_m = s;
  state_.speed_mps = speed_mps;
  state_.passed.fill(false);
  info_ = IntersectionInfo{};
  if (!observation.empty()) observe(observation);
}

void IntersectionEnv::observe(std::span<double> observation) const {
  const double inv_l = 1.0 / config_.observation_distance_scale_m,
               inv_v = 1.0 / config_.observation_speed_scale_mps;
  for (std::size_t i = 0; i < kIntersectionVehicles; ++i) {
    observation[2 * i] = (layout_->paths[i].middle_s_m() - state_.s_m[i]) * inv_l;
    observation[2 * i + 1] = (state_.speed_mps[i] - config_.observation_speed_offset_mps) * inv_v;
  }
  if (gap_zones_.empty()) return;
  // Times to a zone's first and last arc length at the current speed (speeds are >= speed_min > 0).
  const double inv_t = 1.0 / config_.observation_conflict_gap_scale_s;
  auto time_to = [&](std::size_t i, double s_m) {
    return std::max(0.0, s_m - state_.s_m[i]) / state_.speed_mps[i];
  };
  std::size_t k = 2 * kIntersectionVehicles;
  for (const ConflictZone& z : gap_zones_) {
    const double a_enter = time_to(z.path_a, z.a_enter_s_m), a_leave = time_to(z.path_a, z.a_leave_s_m);
    const double b_enter = time_to(z.path_b, z.b_enter_s_m), b_leave = time_to(z.path_b, z.b_leave_s_m);
    observation[k++] = (b_enter - a_leave) * inv_t;
    observation[k++] = (a_enter - b_leave) * inv_t;
  }
}

void IntersectionEnv::task_metrics(std::span<double> values) const {
  if (values.size() != 3) return;
  values[0] = info_.collision ? 1.0 : 0.0;
  values[1] = info_.success ? 1.0 : 0.0;
  values[2] = static_cast<double>(info_.vehicles_passed);
}

StepResult IntersectionEnv::step(std::span<const double> action, std::span<double> observation,
                                 std::span<double> risk) {
  StepResult result;
  if (action.size() != kIntersectionVehicles || observation.size() != observation_dim_ || risk.size() != 1) {
    result.status = StepStatus::kBadBufferSize;
    return result;
  }
  for (const double a : action) {
    if (!std::isfinite(a)) {  // rejected at the boundary: the state never sees it
      result.status = StepStatus::kInvalidAction;
      risk[0] = 0.0;
      observe(observation);
      return result;
    }
  }
  // The action is held for action_repeat control periods (one policy decision); rewards add up and
  // the decision ends early when the episode does.
  info_.passed_this_step = 0;
  info_.near_miss_periods = 0;
  double reward = 0.0;
  for (int k = 0; k < config_.action_repeat; ++k) {
    reward += control_period(action);
    if (info_.collision || info_.success || info_.episode_step >= config_.max_episode_steps) break;
  }
  result.reward = reward;
  risk[0] = (info_.collision ? config_.collision_risk : 0.0) + config_.near_miss_risk * info_.near_miss_periods;
  result.terminated = info_.collision || info_.success;
  result.truncated = !result.terminated && info_.episode_step >= config_.max_episode_steps;
  observe(observation);
  return result;
}

double IntersectionEnv::control_period(std::span<const double> action) {
  const double lim = config_.accel_limit_mps2, vmin = config_.speed_min_mps, vmax = config_.speed_max_mps;
  const double period = config_.control_period_s;
  for (std::size_t i = 0; i < kIntersectionVehicles; ++i) {
    info_.accel_mps2[i] = state_.passed[i] ? 0.0 : std::clamp(action[i], -lim, lim);
  }
  int passed_now = 0;
  info_.collision = false;
  info_.success = false;
  info_.collided_a = info_.collided_b = -1;

  // Bodies are tested at k / n of the step, k = 1..n, each time from the exact motion since the step's
  // start; on a collision the state stops there.
  const int n = config_.collision_checks_per_step;
  std::array<double, kIntersectionVehicles> s = state_.s_m, v = state_.speed_mps;
  std::array<bool, kIntersectionVehicles> present{};
  for (int k = 1; k <= n; ++k) {
    const double t = k == n ? period : period * k / n;
    for (std::size_t i = 0; i < kIntersectionVehicles; ++i) {
      if (state_.passed[i]) continue;
      s[i] = state_.s_m[i] + clamped_advance_m(state_.speed_mps[i], info_.accel_mps2[i], t, vmin, vmax, v[i]);
      present[i] = s[i] <= layout_->paths[i].exit_s_m();
    }
    if (bodies_overlap(s, present, info_.collided_a, info_.collided_b)) {
      info_.collision = true;
      break;
    }
  }
  state_.s_m = s;
  state_.speed_mps = v;
  if (config_.near_miss_margin_m > 0.0 && !info_.collision) {
    int a = -1, b = -1;
    if (bodies_overlap(s, present, a, b, config_.near_miss_margin_m)) ++info_.near_miss_periods;
  }
  for (std::size_t i = 0; i < kIntersectionVehicles; ++i) {
    if (!state_.passed[i] && state_.s_m[i] > layout_->paths[i].exit_s_m()) {
      state_.passed[i] = true;
      state_.s_m[i] = layout_->paths[i].exit_s_m();  // frozen at the exit: a constant observation
      ++passed_now;
    }
  }
  info_.passed_this_step += passed_now;
  info_.vehicles_passed += passed_now;
  info_.success = !info_.collision && info_.vehicles_passed == static_cast<int>(kIntersectionVehicles);
  ++info_.episode_step;
  return config_.reward_per_step + config_.reward_per_pass * passed_now +
         (info_.success ? config_.reward_success : 0.0);
}

// ---------------------------------------------------------------------------------------------
// The baseline.

const KeyTable<IntersectionBaselineParams>& intersection_baseline_keys() {
  using C = IntersectionBaselineParams;
  static const KeyTable<C> keys =
      KeyTable<C>()
          .real("controller.time_gap_s", &C::time_gap_s, 0.0, 100.0, "s",
                "the planner's gap between two vehicles' occupations of a conflict zone")
          .real("controller.accel_step_mps2", &C::accel_step_mps2, 1e-3, 100.0, "m/s^2",
                "resolution of the planner's candidate accelerations");
  return keys;
}

IntersectionBaselineParams load_intersection_baseline(Config& cfg) {
  IntersectionBaselineParams p;
  intersection_baseline_keys().read(cfg, p);
  return p;
}

IntersectionBaseline::IntersectionBaseline(const IntersectionSetup& setup,
                                           const IntersectionBaselineParams& params)
    : config_(setup.env), params_(params) {
  if (!setup.layout || setup.layout->paths.size() != kIntersectionVehicles) {
    throw ConfigError("intersection baseline: the layout needs exactly 3 paths");
  }
  if (!(params_.accel_step_mps2 > 0.0) || !(params_.time_gap_s >= 0.0)) {
    throw ConfigError("controller.accel_step_mps2 must be > 0 and controller.time_gap_s >= 0");
  }
  for (std::size_t i = 0; i < kIntersectionVehicles; ++i) exit_s_m_[i] = setup.layout->paths[i].exit_s_m();
  zones_ = find_conflict_zones(*setup.layout, config_.vehicle_length_m, config_.vehicle_width_m);
  const double lim = config_.accel_limit_mps2;
  const auto steps = static_cast<int>(std::floor(2.0 * lim / params_.accel_step_mps2 + 1e-9));
  for (int k = 0; k <= steps; ++k) candidates_.push_back(lim - k * params_.accel_step_mps2);
  if (candidates_.back() > -lim) candidates_.push_back(-lim);
}

std::array<double, kIntersectionVehicles> IntersectionBaseline::accelerations(
    const IntersectionState& st) const {
  constexpr std::size_t kMaxCandidates = 64, kMaxZones = kIntersectionVehicles;  // 3 pairs
  constexpr double kInf = std::numeric_limits<double>::infinity();
  const std::size_t nc = std::min(candidates_.size(), kMaxCandidates);
  const double vmin = config_.speed_min_mps, vmax = config_.speed_max_mps;
  // Occupation windows [t_in, t_out] of every zone by every vehicle under every candidate (t_out < 0:
  // the zone is behind the vehicle).
  struct Window {
    double in = 0.0, out = -1.0;
  };
  std::array<std::array<std::array<Window, kMaxZones>, kMaxCandidates>, kIntersectionVehicles> w{};
  std::array<std::array<double, kMaxCandidates>, kIntersectionVehicles> t_exit{};
  for (std::size_t i = 0; i < kIntersectionVehicles; ++i) {
    if (st.passed[i]) continue;
    for (std::size_t c = 0; c < nc; ++c) {
      const double a = candidates_[c];
      t_exit[i][c] = clamped_time_to_cover_s(exit_s_m_[i] - st.s_m[i], st.speed_mps[i], a, vmin, vmax);
      for (std::size_t z = 0; z < zones_.size() && z < kMaxZones; ++z) {
        const ConflictZone& zone = zones_[z];
        if (!zone.exists || (zone.path_a != i && zone.path_b != i)) continue;
        const double enter = zone.path_a == i ? zone.a_enter_s_m : zone.b_enter_s_m;
        const double leave = zone.path_a == i ? zone.a_leave_s_m : zone.b_leave_s_m;
        if (st.s_m[i] > leave) continue;  // cleared
        w[i][c][z].in = clamped_time_to_cover_s(enter - st.s_m[i], st.speed_mps[i], a, vmin, vmax);
        w[i][c][z].out = clamped_time_to_cover_s(leave - st.s_m[i], st.speed_mps[i], a, vmin, vmax);
      }
    }
  }
  static constexpr std::array<std::array<std::size_t, 3>, 6> kOrders = {
      {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}}};
  std::array<std::size_t, kIntersectionVehicles> best{};
  double best_cost = kInf, best_slack = -kInf;
  bool best_feasible = false;
  for (const auto& order : kOrders) {
    std::array<std::size_t, kIntersectionVehicles> choice{};
    std::array<bool, kIntersectionVehicles> planned{};
    double plan_slack = kInf, cost = 0.0;
    for (const std::size_t k : order) {
      if (st.passed[k]) continue;
      std::size_t pick = 0;
      double pick_slack = -kInf;
      for (std::size_t c = 0; c < nc; ++c) {
        double slack = kInf;  // smallest gap to the planned vehicles' occupations, less the required gap
        for (std::size_t z = 0; z < zones_.size() && z < kMaxZones; ++z) {
          const ConflictZone& zone = zones_[z];
          if (!zone.exists || (zone.path_a != k && zone.path_b != k)) continue;
          const std::size_t m = zone.path_a == k ? zone.path_b : zone.path_a;
          if (!planned[m] || st.passed[m]) continue;
          const Window& mine = w[k][c][z];
          const Window& theirs = w[m][choice[m]][z];
          if (mine.out < 0.0 || theirs.out < 0.0) continue;  // one has cleared the zone
          slack = std::min(slack, std::max(mine.in - theirs.out, theirs.in - mine.out) - params_.time_gap_s);
        }
        if (slack >= 0.0) {  // the fastest conflict-free candidate
          pick = c;
          pick_slack = slack;
          break;
        }
        if (slack > pick_slack) {
          pick = c;
          pick_slack = slack;
        }
      }
      choice[k] = pick;
      planned[k] = true;
      plan_slack = std::min(plan_slack, pick_slack);
      cost += t_exit[k][pick];
    }
    const bool feasible = plan_slack >= 0.0;
    const bool better =
        feasible ? (!best_feasible || cost < best_cost) : (!best_feasible && plan_slack > best_slack);
    if (better) {
      best = choice;
      best_cost = cost;
      best_slack = plan_slack;
      best_feasible = feasible;
    }
  }
  std::array<double, kIntersectionVehicles> accel{};
  for (std::size_t i = 0; i < kIntersectionVehicles; ++i)
    accel[i] = st.passed[i] ? 0.0 : candidates_[best[i]];
  return accel;
}

}  // namespace kerb::sim
