// Episode and training videos of the tasks: a policy drives fresh environments and every step is
// drawn (with frames interpolated between control steps), HUD on top, encoded on its own thread.
#pragma once

#include <cstdint>
#include <string>

#include "kerb/render/scene.hpp"
#include "kerb/sim/intersection.hpp"
#include "kerb/sim/lane_keeping.hpp"

namespace kerb::render {

/// How a video looks.
struct VideoSettings {
  Camera camera = Camera::kChase;
  int width = 640;             ///< frame width (the whole grid for learner videos), pixels
  int height = 480;            ///< frame height, pixels
  AntiAliasing anti_aliasing;  ///< default: 2 x 2 supersampling
  int frames_per_step = 3;     ///< frames per control step, poses interpolated (0.1 s steps: 30 fps)
  std::string label;           ///< shown on the HUD, e.g. "PCPO" or "baseline"
  int epoch = -1;              ///< shown on the HUD when >= 0
};

/// How long an intersection video holds the frame of a collision, ringed, before the next episode, s.
inline constexpr double kCollisionHoldSeconds = 1.0;

/// What a render wrote.
struct RenderSummary {
  std::string path;   ///< the video file (after any codec fallback), or empty
  std::string codec;  ///< its codec
  long frames = 0;    ///< frames written
  long steps = 0;     ///< environment steps driven
  double seconds = 0.0;
};

/// Renders `episodes` lane-keeping episodes of `policy` (seeds from Rng(seed), as
/// studies::evaluate_lane_keeping draws them) into the video `path`; with `still_png` not empty, also writes
/// the first episode's frame at one third of its length there. Throws RenderError (files) or ConfigError.
RenderSummary render_lane_keeping(const sim::LaneKeepingSetup& setup, const sim::LaneKeepingPolicy& policy,
                                  int episodes, std::uint64_t seed, const VideoSettings& settings,
                                  const std::string& path, const std::string& still_png = "");

/// One episode of each of `learners` parallel car-learners (learner i starts on its own stretch of
/// the loop, as in training), side by side in a grid (2 x 2 for 4 learners, like the paper's Fig. 3),
/// each cell with its HUD.
RenderSummary render_lane_keeping_learners(const sim::LaneKeepingSetup& setup,
                                           const sim::LaneKeepingPolicy& policy, int learners,
                                           std::uint64_t seed, const VideoSettings& settings,
                                           const std::string& path);

/// Renders intersection episodes of `policy` (the three vehicles' accelerations), each vehicle's path in its
/// colour; an episode that ends in a collision holds its last frame, the collision ringed, for
/// kCollisionHoldSeconds.
RenderSummary render_intersection(const sim::IntersectionSetup& setup, const sim::IntersectionPolicy& policy,
                                  int episodes, std::uint64_t seed, const VideoSettings& settings,
                                  const std::string& path, const std::string& still_png = "");

/// One intersection episode per learner (learner i: seed stream i), side by side in a grid.
RenderSummary render_intersection_learners(const sim::IntersectionSetup& setup,
                                           const sim::IntersectionPolicy& policy, int learners,
                                           std::uint64_t seed, const VideoSettings& settings,
                                           const std::string& path);

}  // namespace kerb::render
