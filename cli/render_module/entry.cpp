// The render module's one entry point (see cli/render_module.hpp): kerb::render behind a table of
// functions, so that the kerb executable loads the rendering stack only when it draws.
#include "kerb/render/task_video.hpp"
#include "render_module.hpp"

extern "C" __attribute__((visibility("default"))) const kerb::cli::RenderModule* kerb_render_module() {
  static const kerb::cli::RenderModule module{&kerb::render::render_task, &kerb::render::render_task_learners,
                                              &kerb::render::parse_camera};
  return &module;
}
