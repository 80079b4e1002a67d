#include "kerb/agents/learners.hpp"

#include <gtest/gtest.h>

#include <memory>
#include <vector>

#include "kerb/sim/config.hpp"
#include "kerb/sim/lane_keeping.hpp"
#include "support/alloc_counter.hpp"

namespace kerb::agents {
namespace {

const sim::LaneKeepingSetup& setup() {
  static const sim::LaneKeepingSetup s = [] {
    sim::Config config = sim::Config::load(sim::assets_dir() + "/presets/lane_keeping.toml");
    auto loaded = sim::load_lane_keeping(config);
    loaded.env.max_episode_steps = 20;  // episodes end inside and across the 16-step iterations
    return loaded;
  }();
  return s;
}

ParallelLearners make_learners(std::uint64_t seed, std::size_t n = 4) {
  std::vector<std::unique_ptr<sim::Env>> envs;
  for (std::size_t i = 0; i < n; ++i) {
    auto config = setup().env;
    config.start_stretch_count = static_cast<int>(n);
    config.start_stretch_index = static_cast<int>(i);
    envs.push_back(std::make_unique<sim::LaneKeepingEnv>(setup().road, setup().vehicle, config));
  }
  return ParallelLearners(std::move(envs), seed, 16);
}

GaussianPolicy make_policy() {
  const sim::LaneKeepingEnv env(setup());
  GaussianPolicy policy(2, env.spec().action_low, env.spec().action_high);
  sim::Rng rng(1);
  policy.init(rng);
  return policy;
}

// Everything a learner recorded, flattened, for bit-for-bit comparisons.
std::vector<double> flatten(const ParallelLearners& learners) {
  std::vector<double> out;
  for (const SampleSet& s : learners.sets()) {
    for (const Eigen::MatrixXd* m :
         {&s.observations, &s.actions, &s.old_mean, &s.old_std, &s.risks, &s.final_observations}) {
      out.insert(out.end(), m->data(), m->data() + m->size());
    }
    out.insert(out.end(), s.log_probs.data(), s.log_probs.data() + s.log_probs.size());
    out.insert(out.end(), s.rewards.data(), s.rewards.data() + s.rewards.size());
    out.insert(out.end(), s.cut_observation.data(), s.cut_observation.data() + s.cut_observation.size());
    for (const StepEnd e : s.ends) out.push_back(static_cast<double>(e));
    for (const EpisodeStats& e : s.finished)
      out.insert(out.end(), {e.episode_return, e.risk, double(e.length)});
  }
  return out;
}

std::vector<double> run(std::uint64_t seed, int threads, int iterations = 3) {
  ParallelLearners learners = make_learners(seed);
  const GaussianPolicy policy = make_policy();
  ThreadPool pool(threads);
  std::vector<double> all;
  for (int k = 0; k < iterations; ++k) {
    learners.collect(policy, nullptr, pool);
    const auto f = flatten(learners);
    all.insert(all.end(), f.begin(), f.end());
  }
  return all;
}

TEST(ParallelLearners, ResultsDoNotDependOnTheNumberOfThreads) {
  const auto one = run(42, 1);
  EXPECT_EQ(one, run(42, 2));
  EXPECT_EQ(one, run(42, 3));
  EXPECT_EQ(one, run(42, 8));
}

TEST(ParallelLearners, SeedFixesTheResultAndLearnersDiffer) {
  EXPECT_EQ(run(7, 2), run(7, 2));
  EXPECT_NE(run(7, 2), run(8, 2));
  ParallelLearners learners = make_learners(7);
  ThreadPool pool(2);
  learners.collect(make_policy(), nullptr, pool);
  EXPECT_NE(learners.sets()[0].actions, learners.sets()[1].actions);            // own action streams
  EXPECT_NE(learners.sets()[0].observations, learners.sets()[1].observations);  // own stretches
}

TEST(ParallelLearners, EpisodesSpanIterationCutsAndEndsAreRecorded) {
  // 20-step episodes and 16-step iterations: the first episode of each learner ends at step 4 of the
  // second iteration (truncated, with its final observation), the next one starts at once.
  ParallelLearners learners = make_learners(3, 2);
  const GaussianPolicy policy = make_policy();
  ThreadPool pool(1);
  learners.collect(policy, nullptr, pool);
  for (const SampleSet& s : learners.sets()) {
    EXPECT_TRUE(s.finished.empty());
    for (const StepEnd e : s.ends) EXPECT_EQ(e, StepEnd::kContinues);
  }
  learners.collect(policy, nullptr, pool);
  for (const SampleSet& s : learners.sets()) {
    int truncations = 0;
    for (Eigen::Index t = 0; t < s.size(); ++t) {
      if (s.ends[static_cast<std::size_t>(t)] == StepEnd::kTruncated) {
        EXPECT_EQ(t, 3);
        ++truncations;
        // the next step is the new episode's first, not the final observation
        EXPECT_NE(s.observations(0, t + 1), s.final_observations(0, t));
      }
    }
    EXPECT_EQ(truncations, 1);
    ASSERT_EQ(s.finished.size(), 1u);
    EXPECT_EQ(s.finished[0].length, 20);
    EXPECT_TRUE(s.finished[0].truncated);
  }
}

TEST(ParallelLearners, LogProbsAreThoseOfTheRecordedActions) {
  ParallelLearners learners = make_learners(5, 2);
  const GaussianPolicy policy = make_policy();
  ThreadPool pool(2);
  learners.collect(policy, nullptr, pool);
  PolicyWorkspace ws;
  for (const SampleSet& s : learners.sets()) {
    const Eigen::VectorXd lp = policy.log_prob(s.observations, s.actions, ws);
    for (Eigen::Index t = 0; t < s.size(); ++t) EXPECT_NEAR(lp(t), s.log_probs(t), 1e-12);
  }
}

TEST(ParallelLearners, CollectDoesNotAllocateAfterTheFirstIteration) {
  if (!test::allocation_counting_enabled())
    GTEST_SKIP() << "allocation counting is off under AddressSanitizer";
  ParallelLearners learners = make_learners(5);
  const GaussianPolicy policy = make_policy();
  ThreadPool pool(1);  // the caller's thread only: worker threads count their own allocations
  learners.collect(policy, nullptr, pool);
  const test::AllocationGuard guard;
  for (int k = 0; k < 5; ++k) learners.collect(policy, nullptr, pool);
  EXPECT_EQ(guard.count(), 0u);
}

}  // namespace
}  // namespace kerb::agents
