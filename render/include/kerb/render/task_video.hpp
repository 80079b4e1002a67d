// Videos of any task (kerb::tasks::Task): the layer that puts the renderers on top of the task library.
#pragma once

#include <cstdint>
#include <string>

#include "kerb/render/episode.hpp"
#include "kerb/tasks/task.hpp"

namespace kerb::render {

/// Renders `episodes` episodes of `policy` (nullptr: the task's baseline controller) into the video
/// `path`, and a still into `still_png` when it is not empty (render_lane_keeping, render_intersection).
RenderSummary render_task(const tasks::Task& task, const tasks::ObservationPolicy* policy, int episodes,
                          std::uint64_t seed, const VideoSettings& settings, const std::string& path,
                          const std::string& still_png = "");

/// The training video: one episode per parallel learner, side by side.
RenderSummary render_task_learners(const tasks::Task& task, const tasks::ObservationPolicy& policy, int learners,
                                   std::uint64_t seed, const VideoSettings& settings, const std::string& path);

}  // namespace kerb::render
