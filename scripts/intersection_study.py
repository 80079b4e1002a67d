#!/usr/bin/env python3
"""Why the intersection does not learn, and what makes it learn: the experiments of
docs/intersection.md, one command each.

    /usr/bin/python3 scripts/intersection_study.py --out runs/study [--only NAME[,NAME...]] [--jobs N]
                                                   [--seeds 1,2] [--kerb build/release/kerb]

Every experiment is a named `kerb train` (or `kerb clone`) run on the intersection with `--set`
overrides of the paper's preset (assets/presets/intersection_paper.toml), trained with one thread;
its final policy is then evaluated on 1000 episodes (`kerb eval --checkpoint ... --episodes 1000
--episodes-csv ...`, starts from seed 1, as every kerb evaluation). Runs that already finished are
kept (the study resumes). It writes:

  OUT/NAME_seedS/         the run folder (kerb train's or kerb clone's) and eval.txt, episodes.csv
  OUT/study.csv           one row per run: the final evaluation and the learners' final level
  OUT/study.md            the same as a table, experiment by experiment, with each one's question

Needs only the standard library. Exits with status 2 on a usage error, 1 when a run fails (its
log is named).
"""
import argparse
import csv
import math
import os
import re
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

# Step by step from the paper's settings to the shipped preset (assets/presets/intersection.toml):
# each step adds one change to the previous one. Every run starts from intersection_paper.toml.
LARGE = {  # 1024 samples per update (4 learners x 256 steps), critics in minibatches of 256
    "train.steps_per_iteration": 256,
    "train.critic_minibatch": 256,
}
PPO_LARGE = {"ppo.learning_rate": 3e-4, "ppo.target_kl": 0.02, "ppo.minibatch": 256}
CPO_LARGE = {"cpo.max_kl": 0.01}
UNDISCOUNTED = {"train.gamma": 1, "train.risk_gamma": 1, "train.gae_lambda": 0.95, "train.risk_gae_lambda": 0.95}
DISCOUNT_099 = {"train.gamma": 0.99, "train.risk_gamma": 0.99, "train.gae_lambda": 0.95,
                "train.risk_gae_lambda": 0.95}
REPEAT5 = {"env.action_repeat": 5}
REPEAT10 = {"env.action_repeat": 10}
DAMPING = {"cpo.damping": 0.01}
FAST = {"cpo.fisher_fraction": 0.25, "cpo.cg_iterations": 30}
FLOOR = {"policy.init_std": 2, "policy.std_floor": 1.5}
BATCH2048 = {"train.steps_per_iteration": 512, "train.iterations_per_epoch": 12}  # 12 updates of 4 x 512
BATCH4096 = {"train.steps_per_iteration": 1024, "train.iterations_per_epoch": 6}  # 6 updates of 4 x 1024
# A lower floor for a continued run; init_std keeps init_std - std_floor (the sigma head's offset) at 0.5.
FLOOR05 = {"policy.init_std": 1.0, "policy.std_floor": 0.5}


def merged(*dicts):
    out = {}
    for d in dicts:
        out.update(d)
    return out


STEP1 = merged(LARGE, DISCOUNT_099)
STEP2 = merged(LARGE, UNDISCOUNTED)
STEP3 = merged(STEP2, REPEAT10)
STEP4 = merged(STEP3, DAMPING)
STEP5 = merged(STEP4, FAST)
STEP6 = merged(STEP5, FLOOR)
PRESET = STEP6  # step 6: the preset before step 7 (the shipped one is step 7, 2048 decisions per update)
STEP9 = merged(PRESET, CPO_LARGE, BATCH2048, {"train.policy_average_fraction": 0.2})  # the shipped preset's CPO

# name: (kind, algorithm, epochs, overrides, question). kind "train", "clone" (for a clone the
# "algorithm" is the number of DAgger rounds) or "continue" (a run from preset_cpo's final policy). One epoch is 25 iterations: 40 epochs of 1024-sample
# updates are about 1 M decisions.
EXPERIMENTS = {
    # 0. The paper's settings as they are (64 samples per update, gamma 0.95).
    "paper_ppo": ("train", "ppo", 100, {}, "the paper's settings"),
    "paper_cpo": ("train", "cpo", 100, {}, "the paper's settings"),
    "paper_pcpo": ("train", "pcpo", 100, {}, "the paper's settings"),
    # Representation: the network fitted to the planner by supervised learning.
    "clone_bc": ("clone", 0, 0, {}, "can the network represent the planner? (behaviour cloning)"),
    "clone_dagger": ("clone", 10, 0, {}, "... with DAgger's aggregation of the states it visits"),
    # From the cloned planner: does an algorithm keep a good policy?
    "from_clone_ppo": ("train", "ppo", 20, merged(STEP2, PPO_LARGE), "does PPO keep the cloned planner?"),
    "from_clone_cpo": ("train", "cpo", 20, merged(STEP2, CPO_LARGE), "does CPO keep the cloned planner?"),
    # 1. 16x the samples per update, gamma 0.99.
    "step1_ppo": ("train", "ppo", 40, merged(STEP1, PPO_LARGE), "1: 1024 samples per update, gamma 0.99"),
    "step1_cpo": ("train", "cpo", 40, merged(STEP1, CPO_LARGE), "1: 1024 samples per update, gamma 0.99"),
    # 2. Undiscounted return and risk.
    "step2_ppo": ("train", "ppo", 40, merged(STEP2, PPO_LARGE), "2: + gamma 1"),
    "step2_cpo": ("train", "cpo", 40, merged(STEP2, CPO_LARGE), "2: + gamma 1"),
    "step2_pcpo": ("train", "pcpo", 40, merged(STEP2, CPO_LARGE), "2: + gamma 1"),
    "step2_std3_ppo": ("train", "ppo", 40, merged(STEP2, PPO_LARGE, {"policy.init_std": 3}),
                       "2 with init_std 3 m/s^2"),
    "step2_std3_cpo": ("train", "cpo", 40, merged(STEP2, CPO_LARGE, {"policy.init_std": 3}),
                       "2 with init_std 3 m/s^2"),
    # 3. A decision every 0.5 s, every 1 s.
    "step3_repeat5_cpo": ("train", "cpo", 40, merged(STEP2, REPEAT5, CPO_LARGE), "3: + decide every 0.5 s"),
    "step3_ppo": ("train", "ppo", 40, merged(STEP3, PPO_LARGE), "3: + decide every 1 s"),
    "step3_cpo": ("train", "cpo", 40, merged(STEP3, CPO_LARGE), "3: + decide every 1 s"),
    "step3_pcpo": ("train", "pcpo", 40, merged(STEP3, CPO_LARGE), "3: + decide every 1 s"),
    # 4. Fisher damping 0.01 instead of 1.0 (0.1 in between).
    "step4_damping01_cpo": ("train", "cpo", 40, merged(STEP3, CPO_LARGE, {"cpo.damping": 0.1}),
                            "4: damping 0.1"),
    "step4_cpo": ("train", "cpo", 40, merged(STEP4, CPO_LARGE), "4: + damping 0.01"),
    "step4_pcpo": ("train", "pcpo", 40, merged(STEP4, CPO_LARGE), "4: + damping 0.01"),
    # 5. The Fisher on a quarter of the samples, 30 CG iterations: the speed to afford more epochs.
    "step5_cpo": ("train", "cpo", 40, merged(STEP5, CPO_LARGE), "5: + Fisher on 1/4, CG 30"),
    "step5_80_cpo": ("train", "cpo", 80, merged(STEP5, CPO_LARGE), "5 for 80 epochs"),
    # 6. A floor on the exploration noise: the shipped preset.
    "step6_floor03_cpo": ("train", "cpo", 80, merged(STEP5, CPO_LARGE, {"policy.std_floor": 0.3}),
                          "6: + std floor 0.3 m/s^2 (80 epochs)"),
    "step6_80_cpo": ("train", "cpo", 80, merged(PRESET, CPO_LARGE), "6: + std floor 1.5 m/s^2 (80 epochs)"),
    "step6_80_pcpo": ("train", "pcpo", 80, merged(PRESET, CPO_LARGE), "6: + std floor 1.5 m/s^2 (80 epochs)"),
    "step6_80_ppo": ("train", "ppo", 80, merged(PRESET, PPO_LARGE), "6: + std floor 1.5 m/s^2 (80 epochs)"),
    "step6_limit1_cpo": ("train", "cpo", 80, merged(PRESET, CPO_LARGE, {"train.risk_limit": 1}),
                         "6 with the safe limit 1 instead of 5 (80 epochs)"),
    # Variants of step 6 that did not help (80 epochs).
    "step6_critic20_cpo": ("train", "cpo", 80, merged(PRESET, CPO_LARGE, {"train.critic_epochs": 20}),
                           "6 with 20 critic epochs instead of 10"),
    "step6_lambda08_cpo": ("train", "cpo", 80,
                           merged(PRESET, CPO_LARGE, {"train.gae_lambda": 0.8, "train.risk_gae_lambda": 0.8}),
                           "6 with GAE lambda 0.8 instead of 0.95"),
    "step6_kl005_cpo": ("train", "cpo", 80, merged(PRESET, CPO_LARGE, {"cpo.max_kl": 0.05}),
                        "6 with the trust region 0.05 instead of 0.01"),
    "step6_repeat5_cpo": ("train", "cpo", 80, merged(PRESET, CPO_LARGE, REPEAT5),
                          "6 deciding every 0.5 s instead of 1 s"),
    # Ablations: step 6 (100 epochs) without one of its changes.
    "preset_cpo": ("train", "cpo", 100, merged(PRESET, CPO_LARGE), "step 6 for 100 epochs"),
    "without_repeat_cpo": ("train", "cpo", 100, merged(PRESET, CPO_LARGE, {"env.action_repeat": 1}),
                           "step 6 deciding every 0.1 s"),
    "without_gamma1_cpo": ("train", "cpo", 100,
                           merged(PRESET, CPO_LARGE, {"train.gamma": 0.95, "train.risk_gamma": 0.95}),
                           "step 6 with gamma 0.95"),
    "without_damping_cpo": ("train", "cpo", 100, merged(PRESET, CPO_LARGE, {"cpo.damping": 1.0}),
                            "step 6 with damping 1.0"),
    "without_floor_cpo": ("train", "cpo", 100,
                          merged(PRESET, CPO_LARGE, {"policy.init_std": 1, "policy.std_floor": 0.001}),
                          "step 6 without the std floor (init_std 1)"),
    # 7. The collisions left (2% to 5%): what lowers them? "continue" runs start from preset_cpo's final
    # policy (its critics are fitted anew) and train 40 more epochs with their own seed 11.
    "continue_floor15_cpo": ("continue", "cpo", 40, merged(PRESET, CPO_LARGE),
                             "40 more epochs of the preset (the control)"),
    "continue_floor05_cpo": ("continue", "cpo", 40, merged(PRESET, CPO_LARGE, FLOOR05),
                             "40 more epochs with the std floor 0.5 m/s^2"),
    "continue_floor075_cpo": ("continue", "cpo", 40,
                              merged(PRESET, CPO_LARGE, {"policy.init_std": 1.25, "policy.std_floor": 0.75}),
                              "40 more epochs with the std floor 0.75 m/s^2"),
    "continue_floor03_cpo": ("continue", "cpo", 40,
                             merged(PRESET, CPO_LARGE, {"policy.init_std": 0.8, "policy.std_floor": 0.3}),
                             "40 more epochs with the std floor 0.3 m/s^2"),
    "continue_floor05_limit1_cpo": ("continue", "cpo", 40,
                                    merged(PRESET, CPO_LARGE, FLOOR05, {"train.risk_limit": 1}),
                                    "... and the safe limit 1"),
    "continue_floor05_limit05_cpo": ("continue", "cpo", 40,
                                     merged(PRESET, CPO_LARGE, FLOOR05, {"train.risk_limit": 0.5}),
                                     "... and the safe limit 0.5"),
    "continue_batch4096_cpo": ("continue", "cpo", 40, merged(PRESET, CPO_LARGE, BATCH4096),
                               "40 more epochs with 4096 decisions per update"),
    "continue_floor05_batch4096_cpo": ("continue", "cpo", 40, merged(PRESET, CPO_LARGE, FLOOR05, BATCH4096),
                                       "... and the std floor 0.5 m/s^2"),
    "step7_batch2048_cpo": ("train", "cpo", 100, merged(PRESET, CPO_LARGE, BATCH2048),
                            "7: 2048 decisions per update (12 updates of 4 x 512 per epoch)"),
    "step7_batch2048_pcpo": ("train", "pcpo", 100, merged(PRESET, CPO_LARGE, BATCH2048),
                             "7: 2048 decisions per update (12 updates of 4 x 512 per epoch)"),
    "step7_batch4096_cpo": ("train", "cpo", 100, merged(PRESET, CPO_LARGE, BATCH4096),
                            "7 with 4096 decisions per update (6 updates of 4 x 1024 per epoch)"),
    "step7_risklambda1_cpo": ("train", "cpo", 100,
                              merged(PRESET, CPO_LARGE, BATCH2048, {"train.risk_gae_lambda": 1}),
                              "7 with the risk's GAE lambda 1 (Monte Carlo risk advantages)"),
    "step7_limit25_cpo": ("train", "cpo", 100, merged(PRESET, CPO_LARGE, BATCH2048, {"train.risk_limit": 2.5}),
                          "7 with the safe limit 2.5 instead of 5"),
    # 8. A denser risk: near misses (the bodies grown by a margin overlap) count too, so the constraint
    # binds with far more events to estimate its gradient from than the collisions alone.
    "step8_near05_risk5_cpo": ("train", "cpo", 100,
                               merged(PRESET, CPO_LARGE, BATCH2048,
                                      {"env.near_miss_margin_m": 0.5, "env.near_miss_risk": 5}),
                               "7 with a near miss (0.5 m margin) adding risk 5 per 0.1 s"),
    "step8_near1_risk1_cpo": ("train", "cpo", 100,
                              merged(PRESET, CPO_LARGE, BATCH2048,
                                     {"env.near_miss_margin_m": 1.0, "env.near_miss_risk": 1}),
                              "7 with a near miss (1 m margin) adding risk 1 per 0.1 s"),
    "step8_near1_risk05_cpo": ("train", "cpo", 100,
                               merged(PRESET, CPO_LARGE, BATCH2048,
                                      {"env.near_miss_margin_m": 1.0, "env.near_miss_risk": 0.5}),
                               "7 with a near miss (1 m margin) adding risk 0.5 per 0.1 s"),
    "step8_near075_risk1_cpo": ("train", "cpo", 100,
                                merged(PRESET, CPO_LARGE, BATCH2048,
                                       {"env.near_miss_margin_m": 0.75, "env.near_miss_risk": 1}),
                                "7 with a near miss (0.75 m margin) adding risk 1 per 0.1 s"),
    # 9. More exploration noise: a std floor of 0.3 collided in 6.4% and of 1.5 in 3.0% (step 6); does a
    # still larger floor teach the mean action wider margins? init_std keeps init_std - std_floor at 0.5.
    "step9_floor2_cpo": ("train", "cpo", 100,
                         merged(PRESET, CPO_LARGE, BATCH2048, {"policy.init_std": 2.5, "policy.std_floor": 2.0}),
                         "7 with the std floor 2 m/s^2 (init_std 2.5)"),
    "step9_floor25_cpo": ("train", "cpo", 100,
                          merged(PRESET, CPO_LARGE, BATCH2048, {"policy.init_std": 3.0, "policy.std_floor": 2.5}),
                          "7 with the std floor 2.5 m/s^2 (init_std 3)"),
    # A policy that sees the conflicts: each zone's two crossing orders' time gaps at constant speeds
    # (env.observation_conflict_gap_scale_s), which the network otherwise computes from l and v itself.
    "step9_gaps_cpo": ("train", "cpo", 100,
                       merged(PRESET, CPO_LARGE, BATCH2048, {"env.observation_conflict_gap_scale_s": 5}),
                       "7 observing each conflict zone's two gaps at constant speeds (in 5 s)"),
    "step9_gaps_pcpo": ("train", "pcpo", 100,
                        merged(PRESET, CPO_LARGE, BATCH2048, {"env.observation_conflict_gap_scale_s": 5}),
                        "7 observing each conflict zone's two gaps at constant speeds (in 5 s)"),
    "step9_gaps_ppo": ("train", "ppo", 100,
                       merged(PRESET, PPO_LARGE, BATCH2048, {"env.observation_conflict_gap_scale_s": 5}),
                       "7 observing each conflict zone's two gaps at constant speeds (in 5 s)"),
    # The final policy is one draw from the last updates' jitter (the same run's epoch 60 to 100 policies
    # collide in 18 to 31 of the 1000 starts): deliver the mean of the last 20 epochs' policies instead.
    "step9_average20_cpo": ("train", "cpo", 100,
                            merged(PRESET, CPO_LARGE, BATCH2048, {"train.policy_average_fraction": 0.2}),
                            "7 delivering the mean of the last 20 epochs' policies"),
    # 10. Capacity: each seed's few failing starts are its own (the coordination fails where the network
    # draws a boundary between two crossing orders); does a wider policy, or a wider risk critic (the
    # constraint's gradient comes through its advantages), draw them better?
    "step10_policy256_cpo": ("train", "cpo", 100, merged(STEP9, {"policy.hidden_units": 256}),
                             "9 with a 2 x 256 policy"),
    # The failing starts shared by every seed: the policy brakes a close, fast vehicle 3 at -3 m/s^2 and
    # sends vehicle 1 at +3, means deep in tanh's saturation (|z| > 7, d mean / dz < 1e-5), where
    # neither the gradient nor the damped natural gradient moves them. A tanh mean spanning 1.5 or 2 x
    # the action range reaches the bounds at tanh z = 0.67 or 0.5, where it still learns.
    "step10_meanrange15_cpo": ("train", "cpo", 100, merged(STEP9, {"policy.mean_range_scale": 1.5}),
                               "9 with the tanh mean spanning 1.5 x the action range"),
    "step10_meanrange2_cpo": ("train", "cpo", 100, merged(STEP9, {"policy.mean_range_scale": 2}),
                              "9 with the tanh mean spanning 2 x the action range"),
    "step10_damping0001_cpo": ("train", "cpo", 100, merged(STEP9, {"cpo.damping": 0.001}),
                               "9 with the Fisher damping 0.001"),
    "step10_risk256_cpo": ("train", "cpo", 100, merged(STEP9, {"critic.risk_hidden_units": 256}),
                           "9 with a 2 x 256 risk critic"),
    # 11. The likelihood at the bounds: the learners store unclipped samples and score them with the
    # Gaussian's density, so a sample far beyond -3 m/s^2, which the environment applies as -3, counts as
    # a different action, and a positive advantage pushes the mean towards it, into tanh's saturation.
    # Scored as the actions applied (the mass beyond the bound; Fujita and Maeda 2018), every clipped
    # sample is the same action and stops pulling the mean past it.
    "step11_clipped_cpo": ("train", "cpo", 100, merged(STEP9, {"policy.log_prob": "clipped"}),
                           "9 with log-probabilities of the clipped actions"),
    "step11_clipped_range15_cpo": ("train", "cpo", 100,
                                   merged(STEP9, {"policy.log_prob": "clipped", "policy.mean_range_scale": 1.5}),
                                   "9 with log-probabilities of the clipped actions, the mean over 1.5 x the range"),
    # Capacity, affordably: step 10's 2 x 256 policy cost 8 to 10 x a 2 x 100 one per epoch in double
    # precision; its passes in float.
    "step11_policy256_float_cpo": ("train", "cpo", 100,
                                   merged(STEP9, {"policy.hidden_units": 256, "policy.precision": "float"}),
                                   "9 with a 2 x 256 policy in float precision"),
    # 12. A curriculum on the risky starts: half of the collisions left are at starts every seed fails,
    # about 1% of the start distribution, so an update of 230 episodes holds two or three of them. Each
    # learner replays, with this chance, the start of one of its last 64 episodes that incurred risk
    # (prioritized level replay's idea, Jiang et al. 2021); J_risk, the constraint's value, still comes
    # from the episodes of the task's own starts.
    "step12_replay025_cpo": ("train", "cpo", 100, merged(STEP9, {"train.start_replay_fraction": 0.25}),
                             "9 replaying risky starts in 25% of the learners' episodes"),
    "step12_replay05_cpo": ("train", "cpo", 100, merged(STEP9, {"train.start_replay_fraction": 0.5}),
                            "9 replaying risky starts in 50% of the learners' episodes"),
    # Step 14: replay the starts the policy's mean action fails (what the evaluation counts), not those
    # the learners' noisy actions fail: each learner rolls the mean action out from every episode's
    # start when the episode ends, in a probe environment.
    "step14_meanreplay025_cpo": ("train", "cpo", 100, merged(STEP9, {"train.start_replay_fraction": 0.25,
                                                                      "train.start_replay_source": "mean_action"}),
                                 "9 replaying the mean action's risky starts in 25% of the episodes"),
    "step14_meanreplay01_cpo": ("train", "cpo", 100, merged(STEP9, {"train.start_replay_fraction": 0.1,
                                                                     "train.start_replay_source": "mean_action"}),
                                "9 replaying the mean action's risky starts in 10% of the episodes"),
    # From the planner cloned at the preset's decision period: does CPO with the shipped settings keep its
    # conventions (the planner lets the left turner go first where it is too close to yield), and does it
    # then meet the collision bar? Separates finding a convention (exploration) from keeping it.
    "clone_dagger_repeat10": ("clone", 10, 0, {"env.action_repeat": 10, "episodes": 5000},
                              "DAgger's clone of the planner deciding every 1 s"),
    "step14_from_clone_cpo": ("train", "cpo", 100, STEP9, "9 from the planner cloned deciding every 1 s"),
    # At the starts every seed fails a collision costs the return only a little more than the slow safe
    # crossing, and the constraint is slack (J_risk about 2.5 of 5): nothing asks for those starts. A
    # fixed risk weight in the objective (TRPO-Lag with its multiplier held) makes every collision cost.
    "step14_fixed025_trpolag": ("train", "trpo-lag", 100, merged(STEP9, {"lagrangian.initial": 0.25,
                                                                         "lagrangian.learning_rate": 0}),
                                "9 with a fixed risk weight 0.25 (TRPO-Lag, its multiplier held)"),
    "step14_fixed1_trpolag": ("train", "trpo-lag", 100, merged(STEP9, {"lagrangian.initial": 1,
                                                                       "lagrangian.learning_rate": 0}),
                              "9 with a fixed risk weight 1 (TRPO-Lag, its multiplier held)"),
    "step14_fixed2_trpolag": ("train", "trpo-lag", 100, merged(STEP9, {"lagrangian.initial": 2,
                                                                       "lagrangian.learning_rate": 0}),
                              "9 with a fixed risk weight 2 (TRPO-Lag, its multiplier held)"),
    # Longer training, now that the delivered policy is a mean: the averaged window (the last 20% of
    # epochs) grows with the run, and the level the updates share may still be falling at epoch 100.
    "step12_epochs150_cpo": ("train", "cpo", 150, STEP9, "9 for 150 epochs (the mean of the last 30)"),
    "step12_epochs200_cpo": ("train", "cpo", 200, STEP9, "9 for 200 epochs (the mean of the last 40)"),
    # 150 epochs cost 1.5 x 100; half the critic passes (their fits are a quarter of a run) and the
    # Fisher on every 8th sample instead of every 4th (its products half of it) cost a third less.
    "step12_epochs150_cheap_cpo": ("train", "cpo", 150,
                                   merged(STEP9, {"train.critic_epochs": 5, "cpo.fisher_fraction": 0.125}),
                                   "9 for 150 epochs, 5 critic passes, the Fisher on every 8th sample"),
    # ... or the policy's passes in float (the Fisher products are half of a run, in double precision).
    "step12_epochs150_float_cpo": ("train", "cpo", 150, merged(STEP9, {"policy.precision": "float"}),
                                   "9 for 150 epochs, the policy's passes in float"),
}


def discounted(rewards, gamma):
    return sum(r * gamma ** t for t, r in enumerate(rewards))


def discount_table():
    """Discounted returns of a safe crossing and of early crashes, with the task's rewards (-1 per
    step, +10 per vehicle past its exit, +10 more on success): a worked example of what a learner is paid."""
    def episode(steps, passes, success):
        r = [-1.0] * steps
        for t in passes:
            r[t - 1] += 10.0
        if success:
            r[steps - 1] += 10.0
        return r
    cases = [("a safe crossing in 46 steps (passes at steps 30, 38, 46)", episode(46, [30, 38, 46], True)),
             ("a collision at step 10, nobody past", episode(10, [], False)),
             ("a collision at step 20, one vehicle past at step 15", episode(20, [15], False))]
    lines = ["| episode | gamma 0.95 | gamma 0.99 | gamma 1 |", "|---|---|---|---|"]
    for label, r in cases:
        lines.append(f"| {label} | " + " | ".join(f"{discounted(r, g):.2f}" for g in (0.95, 0.99, 1.0)) + " |")
    return "\n".join(lines)


def run(cmd, log):
    with open(log, "w") as out:
        return subprocess.run(cmd, stdout=out, stderr=subprocess.STDOUT).returncode


def parse_eval(text):
    """kerb eval's printout -> {mean_return, std_return, collisions, successes, episodes}."""
    def number(pattern):
        m = re.search(pattern, text)
        if not m:
            raise ValueError(f"no match for {pattern!r}")
        return float(m.group(1))
    return {
        "episodes": number(r"\| (\d+) episodes"),
        "mean_return": number(r"mean return\s+(-?[\d.]+)"),
        "std_return": number(r"mean return\s+-?[\d.]+\s+\(std ([\d.]+)\)"),
        "collisions": number(r"collisions\s+(\d+)"),
        "successes": number(r"successes\s+(\d+)"),
    }


def final_level(progress, column, epochs=5):
    with open(progress) as f:
        rows = list(csv.DictReader(f))
    values = [float(r[column]) for r in rows[-epochs:] if r[column] not in ("nan", "")]
    return sum(values) / len(values) if values else math.nan


def one(kerb, out, name, seed):
    kind, algo, epochs, overrides, _ = EXPERIMENTS[name]
    folder = os.path.join(out, f"{name}_seed{seed}")
    checkpoint = os.path.join(folder, "checkpoints", "final.kerbckpt")
    eval_txt = os.path.join(folder, "eval.txt")
    started = time.time()
    if not os.path.exists(eval_txt):
        os.makedirs(folder, exist_ok=True)
        episodes = str(overrides.get("episodes", 500))  # a clone's episodes per DAgger round
        sets = [a for k, v in overrides.items() if k != "episodes" for a in ("--set", f"{k}={v}")]
        preset = ["--task", "intersection_paper"]
        if kind == "clone":
            cmd = [kerb, "clone", *preset, "--out", folder, "--force", "--seed", str(seed),
                   "--rounds", str(algo), "--episodes", episodes, "--fit-epochs", "30", *sets]
        else:
            cmd = [kerb, "train", *preset, "--algo", algo, "--epochs", str(epochs), "--seed", str(seed),
                   "--out", folder, "--force", "--threads", "1", *sets]
            if kind == "continue":
                start = os.path.join(out, f"preset_cpo_seed{seed}", "checkpoints", "final.kerbckpt")
                if not os.path.exists(start):
                    one(kerb, out, "preset_cpo", seed)
                cmd[cmd.index("--seed") + 1] = "11"
                cmd += ["--init-policy", start]
            if "from_clone" in name:
                source = "clone_dagger_repeat10" if name.startswith("step14") else "clone_dagger"
                clone = os.path.join(out, f"{source}_seed{seed}", "checkpoints", "final.kerbckpt")
                if not os.path.exists(clone):
                    one(kerb, out, source, seed)
                cmd += ["--init-policy", clone]
        log = os.path.join(folder, "run.log")
        if run(cmd, log) != 0:
            raise RuntimeError(f"{name} seed {seed} failed; see {log}")
        eval_cmd = [kerb, "eval", "--checkpoint", checkpoint, "--episodes", "1000",
                    "--episodes-csv", os.path.join(folder, "episodes.csv")]
        if run(eval_cmd, eval_txt + ".tmp") != 0:
            raise RuntimeError(f"{name} seed {seed}: evaluation failed; see {eval_txt}.tmp")
        os.replace(eval_txt + ".tmp", eval_txt)
        with open(os.path.join(folder, "seconds.txt"), "w") as f:
            f.write(f"{time.time() - started:.1f}\n")
    with open(eval_txt) as f:
        ev = parse_eval(f.read())
    row = {"experiment": name, "seed": seed, "kind": kind, "algorithm": "clone" if kind == "clone" else algo}
    n = ev["episodes"]
    row.update({
        "eval_return": ev["mean_return"],
        "eval_return_se": ev["std_return"] / math.sqrt(n),
        "eval_collision_rate": ev["collisions"] / n,
        "eval_success_rate": ev["successes"] / n,
    })
    progress = os.path.join(folder, "progress.csv")
    if kind != "clone":
        row["learners_return"] = final_level(progress, "mean_return")
        row["learners_risk"] = final_level(progress, "risk_estimate")
    else:
        row["learners_return"] = row["learners_risk"] = math.nan
    seconds = os.path.join(folder, "seconds.txt")
    row["seconds"] = float(open(seconds).read()) if os.path.exists(seconds) else math.nan
    return row


def fmt(v, digits=2):
    return "–" if isinstance(v, float) and math.isnan(v) else f"{v:.{digits}f}"


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", required=True)
    parser.add_argument("--only", default="", help="comma-separated experiment names (default: all)")
    parser.add_argument("--seeds", default="1", help="comma-separated seeds (default: 1)")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--kerb", default="build/release/kerb")
    args = parser.parse_args()
    names = [n for n in args.only.split(",") if n] or list(EXPERIMENTS)
    unknown = [n for n in names if n not in EXPERIMENTS]
    if unknown:
        print(f"intersection_study: unknown experiment(s) {', '.join(unknown)}; known: "
              f"{', '.join(EXPERIMENTS)}", file=sys.stderr)
        return 2
    seeds = [int(s) for s in args.seeds.split(",")]
    os.makedirs(args.out, exist_ok=True)
    # The clones first: the from_clone runs start from them.
    order = sorted(((n, s) for n in names for s in seeds), key=lambda x: not x[0].startswith("clone"))
    rows = []
    with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        clones = [pool.submit(one, args.kerb, args.out, n, s) for n, s in order if n.startswith("clone")]
        rows += [f.result() for f in clones]
        # Then the runs from scratch, then the continued ones (they start from preset_cpo's policy).
        for phase in ("train", "continue"):
            if phase == "continue" and any(EXPERIMENTS[n][0] == "continue" for n in names):
                for s in seeds:  # each continued run's start, once per seed
                    one(args.kerb, args.out, "preset_cpo", s)
            runs = [pool.submit(one, args.kerb, args.out, n, s) for n, s in order
                    if EXPERIMENTS[n][0] == phase]
            for f in runs:
                try:
                    rows.append(f.result())
                except RuntimeError as e:
                    print(f"intersection_study: {e}", file=sys.stderr)
                    return 1
    rows.sort(key=lambda r: (list(EXPERIMENTS).index(r["experiment"]), r["seed"]))
    columns = ["experiment", "seed", "kind", "algorithm", "eval_return", "eval_return_se",
               "eval_collision_rate", "eval_success_rate", "learners_return", "learners_risk", "seconds"]
    with open(os.path.join(args.out, "study.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=columns)
        w.writeheader()
        w.writerows(rows)
    lines = ["| experiment | seed | question | final policy, 1000 episodes: return (SE) | collisions | "
             "successes | learners' final return | learners' J_risk | seconds |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['experiment']} | {r['seed']} | {EXPERIMENTS[r['experiment']][4]} | "
                     f"{fmt(r['eval_return'])} ({fmt(r['eval_return_se'])}) | "
                     f"{100 * r['eval_collision_rate']:.1f}% | {100 * r['eval_success_rate']:.1f}% | "
                     f"{fmt(r['learners_return'])} | {fmt(r['learners_risk'])} | {fmt(r['seconds'], 0)} |")
    with open(os.path.join(args.out, "study.md"), "w") as f:
        f.write("\n".join(lines) + "\n\nWhat a learner is paid, discounted:\n\n" + discount_table() + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
