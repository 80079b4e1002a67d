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
  for (int k = 0; k < episodes; ++k) {
    sim::LaneKeepingConfig config = setup.env;
    config.start_stretch_index = k % config.start_stretch_count;
    sim::LaneKeepingEnv env(setup.road, setup.vehicle, config);
    env.reset(seeds.next_u64(), obs);
    CarPose previous = lane_keeping_pose(env, 0);
    double reward = 0.0, episode_return = 0.0;
    risk[0] = 0.0;
    const int still_step = config.max_episode_steps / 3;
    for (;;) {
      act[0] = policy(obs[0], obs[1]);
      const sim::StepResult r = env.step(act, obs, std::span<double>(risk, env.spec().risk_dim()));
      if (r.status != sim::StepStatus::kOk)
        throw sim::ConfigError("render: the policy returned a non-finite steer angle");
      reward = r.reward;
      episode_return += r.reward;
      ++summary.steps;
      // The departure step is drawn where the car left the lane, before the recovery moved it.
      CarPose current = lane_keeping_pose(env, 0);
      if (env.info().departed) {
        current.x_m = previous.x_m, current.y_m = previous.y_m;
      }
      const std::vector<std::string> hud = lane_keeping_hud(env, settings, reward, risk[0], episode_return,
                                                            fmt::format("  episode {}", k + 1));
      for (int f = 1; f <= settings.frames_per_step; ++f) {
        const CarPose pose = lerp(previous, current, static_cast<double>(f) / settings.frames_per_step);
        const bool still = k == 0 && !still_png.empty() && env.info().episode_step == still_step &&
                           f == settings.frames_per_step;
        emit_frame(video, scene.draw(context, {&pose, 1}, settings.camera), settings, hud,
                   still ? &still_png : nullptr);
      }
      previous = lane_keeping_pose(env, 0);
      if (r.terminated || r.truncated) break;
    }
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

  struct Learner {
    std::unique_ptr<sim::LaneKeepingEnv> env;
    double obs[2]{}, risk[2]{}, reward = 0.0, episode_return = 0.0;
    CarPose previous, current;
    bool done = false;
  };
  std::vector<Learner> cars(static_cast<std::size_t>(learners));
  for (int i = 0; i < learners; ++i) {
    sim::LaneKeepingConfig config = setup.env;
    config.start_stretch_count = learners;
    config.start_stretch_index = i;
    Learner& c = cars[static_cast<std::size_t>(i)];
    c.env = std::make_unique<sim::LaneKeepingEnv>(setup.road, setup.vehicle, config);
    c.env->reset(sim::Rng(seed, static_cast<std::uint64_t>(i)).next_u64(), c.obs);
    c.previous = c.current = lane_keeping_pose(*c.env, static_cast<std::size_t>(i));
  }
  std::vector<CarPose> poses(static_cast<std::size_t>(learners));
  for (bool any = true; any;) {
    any = false;
    for (std::size_t i = 0; i < cars.size(); ++i) {
      Learner& c = cars[i];
      c.previous = c.current;
      if (c.done) continue;
      const double act = policy(c.obs[0], c.obs[1]);
      const sim::StepResult r = c.env->step({&act, 1}, c.obs, std::span<double>(c.risk, c.env->spec().risk_dim()));
      if (r.status != sim::StepStatus::kOk)
        throw sim::ConfigError("render: the policy returned a non-finite steer angle");
      c.reward = r.reward;
      c.episode_return += r.reward;
      ++summary.steps;
      c.current = lane_keeping_pose(*c.env, i);
      if (c.env->info().departed) c.current.x_m = c.previous.x_m, c.current.y_m = c.previous.y_m;
      c.done = r.terminated || r.truncated;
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
        draw_hud(cell, lane_keeping_hud(*c.env, settings, c.reward, c.risk[0], c.episode_return,
                                        fmt::format("  learner {}", i + 1)));
      }
      video.submit();
    }
  }
  return finish(video, summary, started);
}

namespace {

// An intersection episode being drawn: the environment, the vehicles' poses and the HUD.
struct IntersectionRun {
  IntersectionRun(const sim::IntersectionSetup& s, std::uint64_t seed) : setup(s), env(s) {
    obs.resize(env.spec().observation_dim());
    act.resize(sim::kIntersectionVehicles);
    risk.resize(env.spec().risk_dim());
    env.reset(seed, obs);
    previous = current = env.state().s_m;
  }
  // Frames drawn for the last env step: frames_per_step per control period it took (an env step holds
  // its action for action_repeat periods, fewer when the episode ends inside it).
  int frames(const VideoSettings& s) const { return s.frames_per_step * std::max(periods, 1); }
  // One control step; false once the episode has ended.
  bool step(const sim::IntersectionPolicy& policy) {
    previous = current;
    if (done) return false;
    const auto a = policy(obs, env.state());
    for (std::size_t v = 0; v < act.size(); ++v) act[v] = a[v];
    const int before = env.info().episode_step;
    const sim::StepResult r = env.step(act, obs, risk);
    periods = env.info().episode_step - before;
    if (r.status != sim::StepStatus::kOk)
      throw sim::ConfigError("render: the policy returned a non-finite action");
    reward = r.reward;
    episode_return += r.reward;
    current = env.state().s_m;
    done = r.terminated || r.truncated;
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
            fmt::format("reward {:+.2f}  return {:+.2f}  risk {:.0f}{}", reward, episode_return,
                        risk.empty() ? 0.0 : risk[0], info.collision ? "  COLLISION" : "")};
  }
  // A ring around the collision, once the episode has ended in one: centred between the two bodies.
  std::vector<GroundRing> rings() const { return done ? collision_rings(env) : std::vector<GroundRing>{}; }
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
  std::vector<double> obs, act, risk;
  std::array<double, sim::kIntersectionVehicles> previous{}, current{};  // arc lengths, m
  double reward = 0.0, episode_return = 0.0;
  int periods = 0;  // control periods of the last env step
  bool done = false;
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
