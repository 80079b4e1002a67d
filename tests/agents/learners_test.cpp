#include "kerb/agents/learners.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "kerb/sim/config.hpp"
#include "kerb/sim/intersection.hpp"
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
// Without `final_observations`, the stale entries of final_observations (those of steps that were not
// truncated) are left out.
std::vector<double> flatten(const ParallelLearners& learners, bool final_observations = true) {
  std::vector<double> out;
  for (const SampleSet& s : learners.sets()) {
    for (const Eigen::MatrixXd* m :
         {&s.observations, &s.actions, &s.old_mean, &s.old_std, &s.risks, &s.final_observations}) {
      if (m == &s.final_observations && !final_observations) continue;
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

// A saved state restored into learners of fresh environments (each replays its episode in progress)
// collects what the original learners collect next, to the bit; a state of other learners is refused.
TEST(ParallelLearners, RestoredStateContinuesTheEpisodesInProgressExactly) {
  const GaussianPolicy policy = make_policy();
  ThreadPool pool(2);
  ParallelLearners original = make_learners(5);
  for (int k = 0; k < 3; ++k) original.collect(policy, nullptr, pool);  // 48 steps: mid-episode
  NamedWords state;
  StateWriter writer(state);
  original.save_state(writer);
  ParallelLearners restored = make_learners(5);
  StateReader reader(state);
  restored.restore_state(reader);
  reader.expect_all_read();
  // What a collect records; final observations where they are meaningful (truncations) only.
  auto recorded = [](const ParallelLearners& learners) {
    std::vector<double> out = flatten(learners, false);
    for (const SampleSet& s : learners.sets())
      for (std::size_t t = 0; t < s.ends.size(); ++t)
        if (s.ends[t] == StepEnd::kTruncated) {
          const auto c = static_cast<Eigen::Index>(t);
          out.insert(out.end(), s.final_observations.col(c).begin(), s.final_observations.col(c).end());
        }
    return out;
  };
  for (int k = 0; k < 3; ++k) {
    original.collect(policy, nullptr, pool);
    restored.collect(policy, nullptr, pool);
    EXPECT_EQ(recorded(original), recorded(restored));
  }
  ParallelLearners fewer = make_learners(5, 3);
  StateReader again(state);
  EXPECT_THROW(fewer.restore_state(again), std::invalid_argument);
  // Another seed's episode does not replay to the saved observation.
  for (auto& [name, words] : state)
    if (name == "learner.1.episode_seed") words[0] ^= 1;
  ParallelLearners other = make_learners(5);
  StateReader changed(state);
  try {
    other.restore_state(changed);
    ADD_FAILURE() << "restored an episode that does not replay";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("learner.1.observation"), std::string::npos) << e.what();
  }
}

// Learners on the intersection with the shipped defaults (decisions every 0.1 s): an untrained policy
// collides in most episodes, so there are risky starts to replay.
ParallelLearners intersection_learners(std::uint64_t seed, StartReplay replay, std::size_t n = 2) {
  static const sim::IntersectionSetup setup = [] {
    sim::Config config;
    return sim::load_intersection(config);
  }();
  std::vector<std::unique_ptr<sim::Env>> envs, probes;
  for (std::size_t i = 0; i < n; ++i) envs.push_back(std::make_unique<sim::IntersectionEnv>(setup));
  if (replay.fraction > 0.0 && replay.source == ReplaySource::kMeanAction)
    for (std::size_t i = 0; i < n; ++i) probes.push_back(std::make_unique<sim::IntersectionEnv>(setup));
  return ParallelLearners(std::move(envs), seed, 256, replay, std::move(probes));
}

GaussianPolicy intersection_policy(const ParallelLearners& learners) {
  GaussianPolicy policy(static_cast<Eigen::Index>(learners.spec().observation_dim()), learners.spec().action_low,
                        learners.spec().action_high);
  sim::Rng rng(3);
  policy.init(rng);
  return policy;
}

// One learner's episodes over several collects: the raw observation each began with, whether it was
// replayed and its risk (the episode in progress at the end is left out).
struct Episode {
  std::vector<double> start;
  bool replayed = false;
  double risk = 0.0;
};
std::vector<std::vector<Episode>> episodes(ParallelLearners& learners, const GaussianPolicy& policy, int collects) {
  ThreadPool pool(2);
  std::vector<std::vector<Episode>> out(learners.size());
  std::vector<std::vector<std::vector<double>>> starts(learners.size());  // of the episodes begun so far
  std::vector<bool> begins(learners.size(), true);
  std::vector<std::size_t> finished(learners.size(), 0);
  for (int k = 0; k < collects; ++k) {
    learners.collect(policy, nullptr, pool);
    for (std::size_t i = 0; i < learners.size(); ++i) {
      const SampleSet& s = learners.sets()[i];
      for (Eigen::Index t = 0; t < s.size(); ++t) {
        if (begins[i]) starts[i].emplace_back(s.raw_observations.col(t).begin(), s.raw_observations.col(t).end());
        begins[i] = s.ends[static_cast<std::size_t>(t)] != StepEnd::kContinues;
      }
      for (const EpisodeStats& e : s.finished) {
        out[i].push_back({starts[i][finished[i]], e.replayed, e.risk});
        ++finished[i];
      }
    }
  }
  return out;
}

// The first observations of episodes reset with `seeds`.
std::vector<std::vector<double>> starts_of(const std::vector<std::uint64_t>& seeds) {
  sim::Config config;
  sim::IntersectionEnv env(sim::load_intersection(config));
  std::vector<std::vector<double>> out;
  for (const std::uint64_t seed : seeds) {
    out.emplace_back(env.spec().observation_dim());
    env.reset(seed, out.back());
  }
  return out;
}

// The starts of the risky episodes among `all`, in order.
std::vector<std::vector<double>> risky_starts_of(const std::vector<Episode>& all) {
  std::vector<std::vector<double>> out;
  for (const Episode& e : all)
    if (e.risk > 0.0) out.push_back(e.start);
  return out;
}

// With a replay fraction, a learner begins about that share of its episodes (once it has a risky start
// to replay) where one of its own earlier risky episodes began, and remembers its risky starts' seeds.
TEST(ParallelLearners, ReplayedEpisodesBeginWhereAnEarlierRiskyOneBegan) {
  ParallelLearners learners = intersection_learners(11, StartReplay{0.5, 100000});
  const GaussianPolicy policy = intersection_policy(learners);
  const auto all = episodes(learners, policy, 30);
  for (std::size_t i = 0; i < all.size(); ++i) {
    SCOPED_TRACE(i);
    std::vector<std::vector<double>> risky;  // the starts of the risky episodes so far
    int replayed = 0, eligible = 0;
    for (const Episode& e : all[i]) {
      if (!risky.empty()) ++eligible;
      if (e.replayed) {
        ++replayed;
        EXPECT_NE(std::find(risky.begin(), risky.end(), e.start), risky.end()) << "a replayed start never risky before";
      }
      if (e.risk > 0.0) risky.push_back(e.start);
    }
    ASSERT_GT(eligible, 100);
    EXPECT_NEAR(static_cast<double>(replayed) / eligible, 0.5, 0.1);
    // The remembered seeds are those of the risky episodes, in order.
    EXPECT_EQ(starts_of(learners.risky_starts(i)), risky);
  }
}

// A learner remembers only its last `capacity` risky starts; without a replay fraction it remembers none
// and draws exactly the episodes of learners built without a replay.
TEST(ParallelLearners, ReplayKeepsTheLastRiskyStartsAndIsOffAtFractionZero) {
  ParallelLearners few = intersection_learners(11, StartReplay{0.5, 3});
  const GaussianPolicy policy = intersection_policy(few);
  const auto all = episodes(few, policy, 5);
  for (std::size_t i = 0; i < few.size(); ++i) {
    const auto risky = risky_starts_of(all[i]);
    ASSERT_GT(risky.size(), 3u);
    EXPECT_EQ(starts_of(few.risky_starts(i)), std::vector<std::vector<double>>(risky.end() - 3, risky.end()));
  }
  ParallelLearners off = intersection_learners(11, StartReplay{0.0, 5});
  ParallelLearners plain = intersection_learners(11, StartReplay{});
  ThreadPool pool(1);
  for (int k = 0; k < 3; ++k) {
    off.collect(policy, nullptr, pool);
    plain.collect(policy, nullptr, pool);
    EXPECT_EQ(flatten(off), flatten(plain));
    EXPECT_TRUE(off.risky_starts(0).empty());
    for (const SampleSet& s : off.sets()) EXPECT_EQ(std::count(s.replayed.begin(), s.replayed.end(), char{1}), 0);
  }
  EXPECT_THROW(intersection_learners(1, StartReplay{1.0, 5}), std::invalid_argument);
  EXPECT_THROW(intersection_learners(1, StartReplay{-0.1, 5}), std::invalid_argument);
  EXPECT_THROW(intersection_learners(1, StartReplay{0.5, 0}), std::invalid_argument);
}

// Whether the policy's mean action, rolled out from an intersection start (reset seed), incurs risk: the
// test's own rollout, as an evaluation runs it.
bool mean_action_risky(const GaussianPolicy& policy, std::uint64_t seed) {
  sim::Config config;
  sim::IntersectionEnv env(sim::load_intersection(config));
  Eigen::VectorXd observation(static_cast<Eigen::Index>(env.spec().observation_dim()));
  Eigen::VectorXd risk(static_cast<Eigen::Index>(env.spec().risk_dim()));
  env.reset(seed, {observation.data(), static_cast<std::size_t>(observation.size())});
  for (int k = 0; k < env.spec().max_episode_steps; ++k) {
    const Eigen::VectorXd action = policy.mean_action(observation);
    const sim::StepResult r = env.step({action.data(), static_cast<std::size_t>(action.size())},
                                       {observation.data(), static_cast<std::size_t>(observation.size())},
                                       {risk.data(), static_cast<std::size_t>(risk.size())});
    if (risk.sum() > 0.0) return true;
    if (r.terminated || r.truncated) return false;
  }
  return false;
}

// With the mean action as the source, a learner remembers the starts of its episodes (fresh or replayed)
// from which the policy's mean action incurs risk, in order, whatever its own noisy episode did; it
// replays them as often as the learners' own risky starts; and every episode reports its start's seed.
TEST(ParallelLearners, MeanActionReplayRemembersTheStartsTheMeanActionFails) {
  const StartReplay replay{0.5, 100000, ReplaySource::kMeanAction};
  ParallelLearners learners = intersection_learners(11, replay);
  // A policy whose mean action is safe from some starts and not from others: every vehicle brakes a
  // little (an untrained policy drives at constant speed and collides in most starts); its noise makes
  // the learners' own episodes differ from the mean action's.
  PolicyConfig noisy;
  noisy.init_std = 2.0;
  GaussianPolicy policy(static_cast<Eigen::Index>(learners.spec().observation_dim()), learners.spec().action_low,
                        learners.spec().action_high, noisy);
  sim::Rng rng(3);
  policy.init(rng);
  policy.params().tail(2 * learners.spec().action_dim()).head(learners.spec().action_dim()).setConstant(-0.3);
  ThreadPool pool(2);
  std::vector<std::vector<std::uint64_t>> risky(learners.size());
  std::vector<int> replayed(learners.size(), 0), eligible(learners.size(), 0), noisy_only(learners.size(), 0);
  for (int k = 0; k < 20; ++k) {
    learners.collect(policy, nullptr, pool);
    for (std::size_t i = 0; i < learners.size(); ++i) {
      for (const EpisodeStats& e : learners.sets()[i].finished) {
        if (!risky[i].empty()) ++eligible[i];
        if (e.replayed) {
          ++replayed[i];
          EXPECT_NE(std::find(risky[i].begin(), risky[i].end(), e.start_seed), risky[i].end())
              << "a replayed start the mean action never failed";
        }
        const bool mean_risky = mean_action_risky(policy, e.start_seed);
        if (mean_risky) risky[i].push_back(e.start_seed);
        if (!mean_risky && e.risk > 0.0) ++noisy_only[i];
      }
    }
  }
  for (std::size_t i = 0; i < learners.size(); ++i) {
    SCOPED_TRACE(i);
    EXPECT_EQ(learners.risky_starts(i), risky[i]);
    ASSERT_GT(risky[i].size(), 20u);
    ASSERT_GT(eligible[i], 100);
    EXPECT_NEAR(static_cast<double>(replayed[i]) / eligible[i], 0.5, 0.1);
    EXPECT_GT(noisy_only[i], 0) << "no episode told the two sources apart";
  }
  // The seeds reported are the starts' (the first observation of an episode is that of its seed).
  const auto all = episodes(learners, policy, 2);
  ThreadPool one(1);
  for (std::size_t i = 0; i < learners.size(); ++i) {
    ASSERT_FALSE(all[i].empty());
    const auto& sets = learners.sets()[i];
    ASSERT_FALSE(sets.finished.empty());
    EXPECT_EQ(starts_of({sets.finished.back().start_seed}).front(), all[i].back().start);
  }
  // Probe environments are needed exactly for this source.
  std::vector<std::unique_ptr<sim::Env>> envs;
  sim::Config config;
  const sim::IntersectionSetup setup = sim::load_intersection(config);
  envs.push_back(std::make_unique<sim::IntersectionEnv>(setup));
  EXPECT_THROW(ParallelLearners(std::move(envs), 1, 16, replay), std::invalid_argument);
  std::vector<std::unique_ptr<sim::Env>> envs2, probes2;
  envs2.push_back(std::make_unique<sim::IntersectionEnv>(setup));
  probes2.push_back(std::make_unique<sim::IntersectionEnv>(setup));
  EXPECT_THROW(ParallelLearners(std::move(envs2), 1, 16, StartReplay{0.5, 8}, std::move(probes2)),
               std::invalid_argument);
}

// A saved state carries the remembered risky starts and whether the episode in progress is replayed: the
// restored learners collect what the original ones do, replays included.
TEST(ParallelLearners, RestoredStateContinuesTheReplayExactly) {
  ParallelLearners original = intersection_learners(13, StartReplay{0.5, 8});
  const GaussianPolicy policy = intersection_policy(original);
  ThreadPool pool(2);
  for (int k = 0; k < 4; ++k) original.collect(policy, nullptr, pool);
  NamedWords state;
  StateWriter writer(state);
  original.save_state(writer);
  ParallelLearners restored = intersection_learners(13, StartReplay{0.5, 8});
  StateReader reader(state);
  restored.restore_state(reader);
  reader.expect_all_read();
  for (int k = 0; k < 4; ++k) {
    original.collect(policy, nullptr, pool);
    restored.collect(policy, nullptr, pool);
    EXPECT_EQ(flatten(original, false), flatten(restored, false));
    for (std::size_t i = 0; i < original.size(); ++i) {
      EXPECT_EQ(original.sets()[i].replayed, restored.sets()[i].replayed);
      EXPECT_EQ(original.risky_starts(i), restored.risky_starts(i));
    }
  }
  // A smaller memory than the saved starts is refused, naming the key.
  ParallelLearners smaller = intersection_learners(13, StartReplay{0.5, 2});
  StateReader again(state);
  try {
    smaller.restore_state(again);
    ADD_FAILURE() << "restored 8 risky starts into a memory of 2";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("train.start_replay_capacity"), std::string::npos) << e.what();
  }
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
  // Nor with the replay of the mean action's risky starts (its probe rollouts).
  ParallelLearners probing = intersection_learners(5, StartReplay{0.5, 16, ReplaySource::kMeanAction});
  const GaussianPolicy crossing = intersection_policy(probing);
  probing.collect(crossing, nullptr, pool);
  const test::AllocationGuard probe_guard;
  for (int k = 0; k < 5; ++k) probing.collect(crossing, nullptr, pool);
  EXPECT_EQ(probe_guard.count(), 0u);
}

}  // namespace
}  // namespace kerb::agents
