// What a frame of each task shows, and single frames of an environment (see frame.hpp).
#include "kerb/render/frame.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

namespace kerb::render {

Scene lane_keeping_scene(const sim::LaneKeepingSetup& setup) {
  Scene scene(setup.vehicle);
  scene.set_road(*setup.road);
  return scene;
}

Scene intersection_scene(const sim::IntersectionSetup& setup) {
  sim::VehicleParams body;  // the task's rectangle, centred on the path point
  body.body_length_m = setup.env.vehicle_length_m;
  body.body_width_m = setup.env.vehicle_width_m;
  body.cg_to_front_axle_m = body.cg_to_rear_axle_m = 0.3 * setup.env.vehicle_length_m;
  Scene scene(body);
  scene.set_intersection(*setup.layout);
  return scene;
}

Scene task_scene(const tasks::Task& task) {
  if (const auto* lane = dynamic_cast<const tasks::LaneKeepingTask*>(&task)) return lane_keeping_scene(lane->setup());
  if (const auto* crossing = dynamic_cast<const tasks::IntersectionTask*>(&task))
    return intersection_scene(crossing->setup());
  throw std::invalid_argument("task_scene: no scene for the task " + task.name());
}

CarPose lane_keeping_pose(const sim::LaneKeepingEnv& env, std::size_t index) {
  CarPose p;
  const sim::BicycleState& s = env.state();
  p.x_m = s.x_m;
  p.y_m = s.y_m;
  p.yaw_rad = s.yaw_rad;
  p.steer_rad = env.info().steer_rad;
  if (env.bullet()) p.roll_rad = env.bullet()->roll_rad();
  p.colour = car_colour(index);
  return p;
}

std::vector<CarPose> intersection_poses(const sim::IntersectionLayout& layout,
                                        const std::array<double, sim::kIntersectionVehicles>& s_m) {
  std::vector<CarPose> p(sim::kIntersectionVehicles);
  for (std::size_t v = 0; v < p.size(); ++v) {
    const sim::PathPose pose = layout.paths[v].at(s_m[v]);
    p[v].x_m = pose.x_m;
    p[v].y_m = pose.y_m;
    p[v].yaw_rad = pose.heading_rad;
    p[v].colour = car_colour(v);
  }
  return p;
}

std::vector<GroundRing> collision_rings(const sim::IntersectionEnv& env) {
  const sim::IntersectionInfo& info = env.info();
  if (!info.collision || info.collided_a < 0 || info.collided_b < 0) return {};
  const sim::PathPose a = env.pose(static_cast<std::size_t>(info.collided_a));
  const sim::PathPose b = env.pose(static_cast<std::size_t>(info.collided_b));
  GroundRing ring;
  ring.x_m = 0.5 * (a.x_m + b.x_m);
  ring.y_m = 0.5 * (a.y_m + b.y_m);
  ring.radius_m = 0.5 * std::hypot(a.x_m - b.x_m, a.y_m - b.y_m) + env.config().vehicle_length_m;
  return {ring};
}

FrameContent frame_content(const sim::Env& env) {
  if (const auto* lane = dynamic_cast<const sim::LaneKeepingEnv*>(&env)) return {{lane_keeping_pose(*lane)}, {}};
  if (const auto* crossing = dynamic_cast<const sim::IntersectionEnv*>(&env))
    return {intersection_poses(crossing->layout(), crossing->state().s_m), collision_rings(*crossing)};
  throw std::invalid_argument("frame_content: no frame for the environment " + env.spec().name);
}

FrameRenderer::FrameRenderer(const tasks::Task& task, const FrameSettings& settings)
    : settings_(settings), scene_(task_scene(task)) {
  GlContext::check(settings.width, settings.height, settings.anti_aliasing);
}

FrameRenderer::~FrameRenderer() = default;

void FrameRenderer::draw_rgb(const FrameContent& content, std::span<std::uint8_t> rgb) {
  const std::size_t pixels = static_cast<std::size_t>(settings_.width) * static_cast<std::size_t>(settings_.height);
  if (rgb.size() != 3 * pixels) {
    throw std::invalid_argument("draw_rgb: the buffer holds " + std::to_string(rgb.size()) + " bytes, a " +
                                std::to_string(settings_.width) + " x " + std::to_string(settings_.height) +
                                " RGB frame " + std::to_string(3 * pixels));
  }
  if (!context_)
    context_ = std::make_unique<GlContext>(settings_.width, settings_.height, settings_.anti_aliasing);
  const std::uint8_t* rgba = scene_.draw(*context_, content.cars, settings_.camera, 0, content.rings);
  for (std::size_t i = 0; i < pixels; ++i) {
    rgb[3 * i] = rgba[4 * i];
    rgb[3 * i + 1] = rgba[4 * i + 1];
    rgb[3 * i + 2] = rgba[4 * i + 2];
  }
}

void FrameRenderer::draw_rgb(const sim::Env& env, std::span<std::uint8_t> rgb) {
  draw_rgb(frame_content(env), rgb);
}

}  // namespace kerb::render
