// What a frame of each task shows, read from an environment's state: the task's scene, its cars'
// poses and the ground rings. The episode videos (episode.hpp) build their frames from these, and
// FrameRenderer draws one frame of an environment as it is now (the Python module's Env.render()).
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include "kerb/render/gl_context.hpp"
#include "kerb/render/scene.hpp"
#include "kerb/sim/env.hpp"
#include "kerb/sim/intersection.hpp"
#include "kerb/sim/lane_keeping.hpp"
#include "kerb/tasks/task.hpp"

namespace kerb::render {

/// The scene of the lane-keeping videos: the road, cars of the setup's vehicle size.
Scene lane_keeping_scene(const sim::LaneKeepingSetup& setup);

/// The scene of the intersection videos: the roads and the paths, cars the task's rectangle centred
/// on their path point.
Scene intersection_scene(const sim::IntersectionSetup& setup);

/// The scene of `task`'s videos (lane_keeping_scene, intersection_scene); throws
/// std::invalid_argument for a task without one.
Scene task_scene(const tasks::Task& task);

/// A lane-keeping car as the videos draw it: its planar pose, applied steer angle, the Bullet car's
/// body roll when it has one, in car_colour(index).
CarPose lane_keeping_pose(const sim::LaneKeepingEnv& env, std::size_t index = 0);

/// The intersection's vehicles at arc lengths `s_m` (m) along their paths, vehicle v in car_colour(v).
std::vector<CarPose> intersection_poses(const sim::IntersectionLayout& layout,
                                        const std::array<double, sim::kIntersectionVehicles>& s_m);

/// A ring around the collision of `env`'s last step, centred between the two bodies; none without one.
std::vector<GroundRing> collision_rings(const sim::IntersectionEnv& env);

/// What one frame shows: the cars (the first is the one the chase and top cameras follow) and the
/// rings on the ground under them.
struct FrameContent {
  std::vector<CarPose> cars;       ///< poses, m and rad
  std::vector<GroundRing> rings;   ///< e.g. around a collision
};

/// The content of a frame of `env` (a sim::LaneKeepingEnv or sim::IntersectionEnv, as the tasks'
/// make_env() makes them) in its current state: what a video draws as the last frame of a control
/// step, but for a lane departure, which the video shows where the car left the lane and this shows
/// where the recovery put it. Throws std::invalid_argument for another environment.
FrameContent frame_content(const sim::Env& env);

/// How a single frame looks.
struct FrameSettings {
  Camera camera = Camera::kChase;  ///< chase, top or overview, as the videos' --camera
  int width = 640;                 ///< frame width, pixels (16..8192 once supersampled)
  int height = 480;                ///< frame height, pixels (16..8192 once supersampled)
  AntiAliasing anti_aliasing;      ///< default: 2 x 2 supersampling, as the videos
};

/// Single frames of one task's environments, drawn by the videos' scene and cameras without the HUD:
/// the frame equals a video frame of the same state outside the HUD's panel (top left). The GL
/// context is made on the first frame and kept for the next ones; a renderer draws on one thread at a
/// time (any thread; its context is made current there).
class FrameRenderer {
 public:
  /// Builds `task`'s scene (no GL context yet). Throws RenderError on settings GlContext refuses and
  /// std::invalid_argument for a task without a scene.
  FrameRenderer(const tasks::Task& task, const FrameSettings& settings);
  ~FrameRenderer();
  FrameRenderer(const FrameRenderer&) = delete;
  FrameRenderer& operator=(const FrameRenderer&) = delete;

  /// Draws `content` and writes its pixels to `rgb`: RGB, 8 bits per channel, top row first, exactly
  /// width x height x 3 bytes (else std::invalid_argument). Throws RenderError when OSMesa fails.
  void draw_rgb(const FrameContent& content, std::span<std::uint8_t> rgb);
  /// draw_rgb of frame_content(env).
  void draw_rgb(const sim::Env& env, std::span<std::uint8_t> rgb);

  /// The settings it draws with.
  const FrameSettings& settings() const { return settings_; }
  /// True once a frame has made the GL context (until release_context()).
  bool has_context() const { return context_ != nullptr; }
  /// Destroys the GL context, on the calling thread; the next frame makes a new one.
  void release_context() { context_.reset(); }

 private:
  FrameSettings settings_;
  Scene scene_;
  std::unique_ptr<GlContext> context_;  // destroyed before scene_, whose vertex buffer goes with it
};

}  // namespace kerb::render
