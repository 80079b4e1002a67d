// Loads the shipped intersection preset through kerb::tasks, evaluates constant speed on 20 of its starts
// and sizes a policy for the task with kerb::algorithms' trainer settings; names the build through
// kerb::training (what a run's run.toml records); counts constant speed's collisions with kerb::studies.
#include <cstdio>

#include "kerb/algorithms/trainer.hpp"
#include "kerb/studies/intersection_evaluation.hpp"
#include "kerb/tasks/task.hpp"
#include "kerb/training/run.hpp"

int main() {
  kerb::sim::Config config = kerb::sim::Config::load(kerb::tasks::preset_path("intersection"));
  kerb::tasks::check_schema(config);
  const auto task = kerb::tasks::load_task(config);
  const kerb::algorithms::TrainerConfig train = kerb::algorithms::load_trainer_config(config);
  const kerb::agents::GaussianPolicy policy = kerb::algorithms::make_policy(task->spec(), train);
  const kerb::tasks::ObservationPolicy still = [](std::span<const double>, std::span<double> a) {
    for (double& x : a) x = 0.0;
  };
  const kerb::tasks::PolicyEvaluation ev = task->evaluate(still, 20, 1);
  std::printf("task %s: %zu observations, %zu actions, policy of %ld parameters; constant speed over %d episodes: "
              "return %.3f, collisions per episode %.2f\n",
              task->name().c_str(), task->spec().observation_dim(), task->spec().action_dim(),
              static_cast<long>(policy.param_count()), ev.episodes, ev.mean_return, ev.violations_per_episode);
  const auto& crossing = dynamic_cast<const kerb::tasks::IntersectionTask&>(*task);
  std::printf("kerb_studies: constant speed collides in %.0f%% of 20 starts\n",
              100.0 * kerb::studies::constant_speed_collision_share(crossing.setup(), 20, 1));
  const kerb::training::BuildInfo& build = kerb::training::build_info();
  std::printf("kerb_training: kerb %s, %s build\n", build.kerb_version.c_str(), build.build_type.c_str());
  return 0;
}
