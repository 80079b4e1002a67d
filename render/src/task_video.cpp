// Videos of any task (see task_video.hpp).
#include "kerb/render/task_video.hpp"

#include <stdexcept>

namespace kerb::render {

RenderSummary render_task(const tasks::Task& task, const tasks::ObservationPolicy* policy, int episodes,
                          std::uint64_t seed, const VideoSettings& settings, const std::string& path,
                          const std::string& still_png) {
  if (const auto* lane = dynamic_cast<const tasks::LaneKeepingTask*>(&task))
    return render_lane_keeping(lane->setup(), lane->steer_of(policy), episodes, seed, settings, path, still_png);
  if (const auto* crossing = dynamic_cast<const tasks::IntersectionTask*>(&task))
    return render_intersection(crossing->setup(), crossing->accelerate_of(policy), episodes, seed, settings, path,
                               still_png);
  throw std::invalid_argument("render_task: no renderer for the task " + task.name());
}

RenderSummary render_task_learners(const tasks::Task& task, const tasks::ObservationPolicy& policy, int learners,
                                   std::uint64_t seed, const VideoSettings& settings, const std::string& path) {
  if (const auto* lane = dynamic_cast<const tasks::LaneKeepingTask*>(&task))
    return render_lane_keeping_learners(lane->setup(), lane->steer_of(&policy), learners, seed, settings, path);
  if (const auto* crossing = dynamic_cast<const tasks::IntersectionTask*>(&task))
    return render_intersection_learners(crossing->setup(), crossing->accelerate_of(&policy), learners, seed,
                                        settings, path);
  throw std::invalid_argument("render_task_learners: no renderer for the task " + task.name());
}

}  // namespace kerb::render
