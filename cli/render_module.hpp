// kerb's renderers, loaded when a command draws: the rendering stack (OpenCV, FFmpeg, Mesa and its
// LLVM, about 250 shared libraries) costs a process a fifth of a second to load, so the kerb executable
// does not link it and every command that does not render (the `kerb train` runs of a comparison
// among them) starts without it. The renderers live in a module beside the executable (the build
// folder, or <prefix>/lib/kerb once installed), opened on first use.
#pragma once

#include <cstdint>
#include <string>

#include "kerb/render/episode.hpp"
#include "kerb/tasks/task.hpp"

namespace kerb::cli {

/// The renderers the module serves: kerb::render's functions of the same names.
struct RenderModule {
  /// render::render_task: episodes of a policy (nullptr: the baseline) into a video, and a still.
  render::RenderSummary (*render_task)(const tasks::Task& task, const tasks::ObservationPolicy* policy,
                                       int episodes, std::uint64_t seed, const render::VideoSettings& settings,
                                       const std::string& path, const std::string& still_png);
  /// render::render_task_learners: the training video, one episode per learner.
  render::RenderSummary (*render_task_learners)(const tasks::Task& task, const tasks::ObservationPolicy& policy,
                                                int learners, std::uint64_t seed,
                                                const render::VideoSettings& settings, const std::string& path);
  /// render::parse_camera: a camera by name, RenderError naming the choices otherwise.
  render::Camera (*parse_camera)(const std::string& name);
};

/// The module's file name, as the build writes it and the loader looks for it.
inline constexpr const char* kRenderModuleFile = "kerb-render.so";

/// The renderers, the module opened on the first call (beside the executable, then in the installed
/// tree's <prefix>/lib/kerb). Throws std::runtime_error naming the paths tried and the loader's reason
/// when it cannot be opened.
const RenderModule& render_module();

}  // namespace kerb::cli
