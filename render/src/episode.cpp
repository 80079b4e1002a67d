#include "kerb/render/episode.hpp"

#include <fmt/format.h>

#include <chrono>
#include <cmath>
#include <memory>
#include <numbers>
#include <vector>

#include "kerb/render/frame.hpp"
#include "kerb/render/video.hpp"
#include "kerb/sim/rng.hpp"
#include "kerb/sim/rollout.hpp"

namespace kerb::render {
namespace {

using Clock = std::chrono::steady_clock;

// Cells of a grid of `count` equal views filling the frame: ceil(sqrt(count)) columns.
struct Grid {
  Grid(int count, const VideoSettings& s) {
    if (count < 1 || count > 64) throw RenderError(fmt::format("render: {} learners (1..64)", count));
    columns = static_cast<int>(std::ceil(std::sqrt(static_cast<double>(count))));
    rows = (count + columns - 1) / columns;
    cell_w = (s.width / columns) & ~1;
    cell_h = (s.height / rows) & ~1;
  }
  cv::Rect cell(int i) const { return {(i % columns) * cell_w, (i / columns) * cell_h, cell_w, cell_h}; }
  int columns = 1, rows = 1, cell_w = 0, cell_h = 0;
};

// Closes the video and fills in what was written.
RenderSummary finish(AsyncVideoFile& video, RenderSummary summary, Clock::time_point started) {
  video.close();
  summary.path = video.path();
  summary.codec = video.codec();
  summary.frames = video.frames();
  summary.seconds = std::chrono::duration<double>(Clock::now() - started).count();
  return summary;
}

// One full-size frame of a single-episode video: the drawn pixels into the encoder's next slot,
// the HUD on top, the still PNG when `still` is set, then handed to the encoder.
void emit_frame(AsyncVideoFile& video, const std::uint8_t* pixels, const VideoSettings& s,
                const std::vector<std::string>& hud, const std::string* still) {
  cv::Mat& frame = video.next_frame();
  rgba_to_bgr(pixels, s.width, s.height, frame);
  draw_hud(frame, hud);
  if (still) write_png(*still, frame);
  video.submit();
}

void check(const VideoSettings& s) {
  if (s.frames_per_step < 1 || s.frames_per_step > 100)
    throw RenderError(fmt::format("render: frames per step {} must be in 1..100", s.frames_per_step));
}

// The pose a share t in [0, 1] of the way from a to b; b itself at t = 1 (a step's last frame is the
// state's own, as frame_content draws it).
CarPose lerp(const CarPose& a, const CarPose& b, double t) {
  CarPose p = b;
  if (t >= 1.0) return p;
  p.x_m = a.x_m + t * (b.x_m - a.x_m);
  p.y_m = a.y_m + t * (b.y_m - a.y_m);
  p.yaw_rad = a.yaw_rad + t * sim::wrap_angle(b.yaw_rad - a.yaw_rad);
  p.roll_rad = a.roll_rad + t * (b.roll_rad - a.roll_rad);
  return p;
}

std::vector<std::string> lane_keeping_hud(const sim::LaneKeepingEnv& env, const VideoSettings& s,
                                          double reward, double risk, double episode_return,
                                          const std::string& who) {
  const sim::LaneKeepingInfo& i = env.info();
  std::vector<std::string> lines;
  lines.push_back(fmt::format("{}{}{}", s.label.empty() ? std::string("kerb") : s.label,
                              s.epoch >= 0 ? fmt::format("  epoch {}", s.epoch) : "", who));
  lines.push_back(fmt::format("t {:5.1f} s  step {:3d}  {:.0f} km/h{}",
                              i.episode_step * env.config().control_period_s, i.episode_step,
                              3.6 * i.speed_mps, env.bullet() ? "  (Bullet)" : ""));
  lines.push_back(fmt::format("d {:+.3f} m  e {:+.3f} rad  steer {:+.3f} rad", i.lateral_m,
                              i.heading_error_rad, i.steer_rad));
  lines.push_back(fmt::format("reward {:+.3f}  return {:+.2f}  risk {:.0f}{}", reward, episode_return, risk,
                              i.departed ? "  LANE DEPARTURE" : ""));
  return lines;
}

}  // namespace

RenderSummary render_lane_keeping(const sim::LaneKeepingSetup& setup, const sim::LaneKeepingPolicy& policy,
                                  int episodes, std::uint64_t seed, const VideoSettings& settings,
                                  const std::string& path, const std::string& still_png) {
  check(settings);
  const auto started = Clock::now();
  GlContext context(settings.width, settings.height, settings.anti_aliasing);
  const Scene scene = lane_keeping_scene(setup);
  const double fps = settings.frames_per_step / setup.env.control_period_s;
  AsyncVideoFile video(path, fps, settings.width, settings.height);
  RenderSummary summary;
  sim::Rng seeds(seed);
  double obs[2], risk[2], act[1];
  const auto steer = [&policy](std::span<const double> o, std::span<double> a) { a[0] = policy(o[0], o[1]); };
  for (int k = 0; k < episodes; ++k) {
    sim::LaneKeepingConfig config = setup.env;
    config.start_stretch_index = k % config.start_stretch_count;
    sim::LaneKeepingEnv env(setup.road, setup.vehicle, config);
    sim::Rollout rollout(env, obs, act, std::span<double>(risk, env.spec().risk_dim()));
    rollout.reset(seeds.next_u64());
    CarPose previous = lane_keeping_pose(env, 0);
    const int still_step = config.max_episode_steps / 3;
    const auto draw = [&](const sim::RolloutStep& step) {
      ++summary.steps;
      // The departure step is drawn where the car left the lane, before the recovery moved it.
      CarPose current = lane_keeping_pose(env, 0);
      if (env.info().departed) {
        current.x_m = previous.x_m, current.y_m = previous.y_m;
      }
      const std::vector<std::string> hud =
          lane_keeping_hud(env, settings, step.result.reward, step.risk[0], rollout.result().episode_return,
                           fmt::format("  episode {}", k + 1));
      for (int f = 1; f <= settings.frames_per_step; ++f) {
        const CarPose pose = lerp(previous, current, static_cast<double>(f) / settings.frames_per_step);
        const bool still = k == 0 && !still_png.empty() && env.info().episode_step == still_step &&
                           f == settings.frames_per_step;
        emit_frame(video, scene.draw(context, {&pose, 1}, settings.camera), settings, hud,
                   still ? &still_png : nullptr);
      }
      previous = lane_keeping_pose(env, 0);
    };
    if (rollout.run(steer, draw).end == sim::RolloutEnd::kFailed)
      throw sim::ConfigError("render: the policy returned a non-finite steer angle");
  }
  return finish(video, summary, started);
}

RenderSummary render_lane_keeping_learners(const sim::LaneKeepingSetup& setup,
                                           const sim::LaneKeepingPolicy& policy, int learners,
                                           std::uint64_t seed, const VideoSettings& settings,
                                           const std::string& path) {
  check(settings);
  const auto started = Clock::now();
  const Grid grid(learners, settings);
  GlContext context(grid.cell_w, grid.cell_h, settings.anti_aliasing);
  const Scene scene = lane_keeping_scene(setup);
  const double fps = settings.frames_per_step / setup.env.control_period_s;
  AsyncVideoFile video(path, fps, grid.cell_w * grid.columns, grid.cell_h * grid.rows);
  RenderSummary summary;

  // The learners' episodes advance in lockstep, a step of each per frame group.
  struct Learner {
    std::unique_ptr<sim::LaneKeepingEnv> env;
    std::unique_ptr<sim::Rollout> rollout;
    CarPose previous, current;
  };
  const auto steer = [&policy](std::span<const double> o, std::span<double> a) { a[0] = policy(o[0], o[1]); };
  std::vector<Learner> cars(static_cast<std::size_t>(learners));
  for (int i = 0; i < learners; ++i) {
    sim::LaneKeepingConfig config = setup.env;
    config.start_stretch_count = learners;
    config.start_stretch_index = i;
    Learner& c = cars[static_cast<std::size_t>(i)];
    c.env = std::make_unique<sim::LaneKeepingEnv>(setup.road, setup.vehicle, config);
    c.rollout = std::make_unique<sim::Rollout>(*c.env);
    c.rollout->reset(sim::Rng(seed, static_cast<std::uint64_t>(i)).next_u64());
    c.previous = c.current = lane_keeping_pose(*c.env, static_cast<std::size_t>(i));
  }
  std::vector<CarPose> poses(static_cast<std::size_t>(learners));
  for (bool any = true; any;) {
    any = false;
    for (std::size_t i = 0; i < cars.size(); ++i) {
      Learner& c = cars[i];
      c.previous = c.current;
      if (c.rollout->done()) continue;
      if (!c.rollout->step(steer))
        throw sim::ConfigError("render: the policy returned a non-finite steer angle");
      ++summary.steps;
      c.current = lane_keeping_pose(*c.env, i);
      if (c.env->info().departed) c.current.x_m = c.previous.x_m, c.current.y_m = c.previous.y_m;
      any = true;
    }
    if (!any) break;
    for (int f = 1; f <= settings.frames_per_step; ++f) {
      const double t = static_cast<double>(f) / settings.frames_per_step;
      for (std::size_t i = 0; i < cars.size(); ++i) poses[i] = lerp(cars[i].previous, cars[i].current, t);
      cv::Mat& frame = video.next_frame();
      for (int i = 0; i < learners; ++i) {
        // Every learner's car is in every cell (they share the loop); each cell follows its own.
        const std::uint8_t* pixels = scene.draw(context, poses, settings.camera, static_cast<std::size_t>(i));
        cv::Mat cell = frame(grid.cell(i));
        rgba_to_bgr(pixels, grid.cell_w, grid.cell_h, cell);
        const Learner& c = cars[static_cast<std::size_t>(i)];
        draw_hud(cell,
                 lane_keeping_hud(*c.env, settings, c.rollout->last().result.reward, c.rollout->risk()[0],
                                  c.rollout->result().episode_return, fmt::format("  learner {}", i + 1)));
      }
      video.submit();
    }
  }
  return finish(video, summary, started);
}

namespace {

// An intersection episode being drawn: the environment, the vehicles' poses and the HUD.
struct IntersectionRun {
  IntersectionRun(const sim::IntersectionSetup& s, std::uint64_t seed) : setup(s), env(s), rollout(env) {
    rollout.reset(seed);
    previous = current = env.state().s_m;
  }
  IntersectionRun(const IntersectionRun&) = delete;  // the rollout steps `env`: never moved
  IntersectionRun& operator=(const IntersectionRun&) = delete;
  // Frames drawn for the last env step: frames_per_step per control period it took (an env step holds
  // its action for action_repeat periods, fewer when the episode ends inside it).
  int frames(const VideoSettings& s) const { return s.frames_per_step * std::max(periods, 1); }
  // One control step; false once the episode has ended.
  bool step(const sim::IntersectionPolicy& policy) {
    previous = current;
    if (rollout.done()) return false;
    const int before = env.info().episode_step;
    const bool stepped = rollout.step([&](std::span<const double> o, std::span<double> a) {
      const std::array<double, sim::kIntersectionVehicles> accel = policy(o, env.state());
      std::copy(accel.begin(), accel.end(), a.begin());
    });
    if (!stepped) throw sim::ConfigError("render: the policy returned a non-finite action");
    periods = env.info().episode_step - before;
    current = env.state().s_m;
    return true;
  }
  std::vector<std::string> hud(const VideoSettings& s, const std::string& who) const {
    const sim::IntersectionInfo& info = env.info();
    return {fmt::format("{}{}{}", s.label.empty() ? std::string("kerb") : s.label,
                        s.epoch >= 0 ? fmt::format("  epoch {}", s.epoch) : "", who),
            fmt::format("t {:5.1f} s  step {:3d}  passed {}", info.episode_step * setup.env.control_period_s,
                        info.episode_step, info.vehicles_passed),
            fmt::format("v {:.1f} / {:.1f} / {:.1f} m/s", env.state().speed_mps[0], env.state().speed_mps[1],
                        env.state().speed_mps[2]),
            fmt::format("reward {:+.2f}  return {:+.2f}  risk {:.0f}{}", rollout.last().result.reward,
                        rollout.result().episode_return, rollout.risk().empty() ? 0.0 : rollout.risk()[0],
                        info.collision ? "  COLLISION" : "")};
  }
  // A ring around the collision, once the episode has ended in one: centred between the two bodies.
  std::vector<GroundRing> rings() const {
    return rollout.done() ? collision_rings(env) : std::vector<GroundRing>{};
  }
  // The poses at a share t in [0, 1] of the last step: each car on its path at the arc length
  // interpolated between the step's ends (exact at both ends, on the path in between).
  std::vector<CarPose> at(double t) const {
    std::array<double, sim::kIntersectionVehicles> s{};
    for (std::size_t v = 0; v < s.size(); ++v)
      s[v] = t >= 1.0 ? current[v] : previous[v] + t * (current[v] - previous[v]);
    return intersection_poses(*setup.layout, s);
  }

  const sim::IntersectionSetup& setup;
  sim::IntersectionEnv env;
  sim::Rollout rollout;  // steps env, in buffers of its own (so env is never moved)
  std::array<double, sim::kIntersectionVehicles> previous{}, current{};  // arc lengths, m
  int periods = 0;  // control periods of the last env step
};

}  // namespace

RenderSummary render_intersection(const sim::IntersectionSetup& setup, const sim::IntersectionPolicy& policy,
                                  int episodes, std::uint64_t seed, const VideoSettings& settings,
                                  const std::string& path, const std::string& still_png) {
  check(settings);
  const auto started = Clock::now();
  GlContext context(settings.width, settings.height, settings.anti_aliasing);
  const Scene scene = intersection_scene(setup);
  AsyncVideoFile video(path, settings.frames_per_step / setup.env.control_period_s, settings.width,
                       settings.height);
  RenderSummary summary;
  sim::Rng seeds(seed);
  bool still_written = still_png.empty();
  for (int k = 0; k < episodes; ++k) {
    IntersectionRun run(setup, seeds.next_u64());
    while (run.step(policy)) {
      ++summary.steps;
      const std::vector<std::string> hud = run.hud(settings, fmt::format("  episode {}", k + 1));
      const int frames = run.frames(settings);
      for (int f = 1; f <= frames; ++f) {
        const std::vector<CarPose> poses = run.at(static_cast<double>(f) / frames);
        // The still: the first episode's last frame of the step that reaches control period 20.
        const bool still = !still_written && k == 0 && run.env.info().episode_step >= 20 && f == frames;
        still_written = still_written || still;
        emit_frame(video, scene.draw(context, poses, settings.camera), settings, hud,
                   still ? &still_png : nullptr);
      }
    }
    // A collision stays on screen for kCollisionHoldSeconds, ringed, before the next episode.
    const std::vector<GroundRing> rings = run.rings();
    if (!rings.empty()) {
      const std::vector<CarPose> poses = run.at(1.0);
      const std::vector<std::string> hud = run.hud(settings, fmt::format("  episode {}", k + 1));
      const int hold = static_cast<int>(std::lround(kCollisionHoldSeconds * settings.frames_per_step /
                                                    setup.env.control_period_s));
      for (int f = 0; f < hold; ++f) {
        emit_frame(video, scene.draw(context, poses, settings.camera, 0, rings), settings, hud, nullptr);
      }
    }
  }
  return finish(video, summary, started);
}

RenderSummary render_intersection_learners(const sim::IntersectionSetup& setup,
                                           const sim::IntersectionPolicy& policy, int learners,
                                           std::uint64_t seed, const VideoSettings& settings,
                                           const std::string& path) {
  check(settings);
  const auto started = Clock::now();
  const Grid grid(learners, settings);
  GlContext context(grid.cell_w, grid.cell_h, settings.anti_aliasing);
  const Scene scene = intersection_scene(setup);
  AsyncVideoFile video(path, settings.frames_per_step / setup.env.control_period_s,
                       grid.cell_w * grid.columns, grid.cell_h * grid.rows);
  RenderSummary summary;
  std::vector<std::unique_ptr<IntersectionRun>> runs;
  for (int i = 0; i < learners; ++i)
    runs.push_back(
        std::make_unique<IntersectionRun>(setup, sim::Rng(seed, static_cast<std::uint64_t>(i)).next_u64()));
  for (;;) {
    bool any = false;
    for (auto& run : runs) {
      if (run->step(policy)) {
        any = true;
        ++summary.steps;
      }
    }
    if (!any) break;
    // The learners' episodes step together: a whole decision's frames (a finished one stands still).
    const int frames = settings.frames_per_step * setup.env.action_repeat;
    for (int f = 1; f <= frames; ++f) {
      cv::Mat& frame = video.next_frame();
      for (int i = 0; i < learners; ++i) {
        const IntersectionRun& run = *runs[static_cast<std::size_t>(i)];
        const std::vector<CarPose> poses = run.at(static_cast<double>(f) / frames);
        const std::uint8_t* pixels = scene.draw(context, poses, settings.camera, 0, run.rings());
        cv::Mat cell = frame(grid.cell(i));
        rgba_to_bgr(pixels, grid.cell_w, grid.cell_h, cell);
        draw_hud(cell, run.hud(settings, fmt::format("  learner {}", i + 1)));
      }
      video.submit();
    }
  }
  return finish(video, summary, started);
}

}  // namespace kerb::render
