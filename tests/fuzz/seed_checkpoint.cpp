// Writes the checkpoint fuzzer's seed: a small policy (one hidden layer of 3), a normalizer, one
// critic, an algorithm state and a training state entry, every section of the format, in a few hundred bytes.
#include <cstdio>
#include <exception>

#include "kerb/agents/checkpoint.hpp"
#include "kerb/sim/rng.hpp"

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s OUT.kerbckpt\n", argv[0]);
    return 2;
  }
  try {
    kerb::agents::PolicyConfig pc;
    pc.hidden = {3};
    kerb::agents::GaussianPolicy policy(2, {-0.5}, {0.5}, pc);
    kerb::agents::CriticConfig cc;
    cc.hidden = {2};
    kerb::agents::Critic critic(2, cc);
    kerb::sim::Rng rng(1);
    policy.init(rng);
    critic.init(rng);
    kerb::agents::RunningNormalizer normalizer(2);
    normalizer.update(Eigen::MatrixXd::Ones(2, 3));
    kerb::agents::Checkpoint c{policy, normalizer, {{"value", critic}}, {{"lagrangian.lambda", {0.5}}},
                                 {{"counters", {1, 0, 2, 64}}}, kerb::agents::kCheckpointFormatVersion};
    kerb::agents::save_checkpoint(argv[1], c);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "seed_checkpoint: %s\n", e.what());
    return 1;
  }
  return 0;
}
