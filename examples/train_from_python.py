"""Train Parallel CPO on lane keeping from Python for 20 of the paper's epochs, printing each, then drive
the trained policy in the run's own environment. The run folder, runs/train_from_python, is the one
`kerb train --task lane_keeping --algo pcpo --seed 1 --epochs 20 --out runs/train_from_python` writes
(build/release/kerb eval --checkpoint runs/train_from_python/checkpoints/final.kerbckpt --episodes 20
prints the same mean return). Ctrl-C stops the training cleanly; kerb.resume("runs/train_from_python")
continues it. Run with (a few seconds on 2 cores)
PYTHONPATH=build/release/python /usr/bin/python3 examples/train_from_python.py"""

import numpy as np

import kerb


def show(stats):
    risk = max(stats["risk_estimate"], 0.0)  # J_risk sums risks: a critic's undershoot shows as 0, as kerb train's
    print(f"epoch {stats['epoch']:2d}: return {stats['mean_return']:9.2f} | J_risk {risk:6.3f} "
          f"| lane departures {stats['violations']:3d} | eval return {stats['eval_return']:8.2f}")


run = kerb.train("lane_keeping", "pcpo", "runs/train_from_python", seed=1, epochs=20, force=True, on_epoch=show)
print(f"trained {run.epochs} epochs, {run.iterations} policy updates: {run.checkpoint}")

# The trained policy's mean action on the run's configuration, 20 episodes from kerb eval's seed.
policy = kerb.load_policy(run.checkpoint)
env = kerb.make(str(run.run_dir / "config.toml"))
returns, departures = [], 0
obs, _ = env.reset(seed=1)
for _ in range(20):
    total = 0.0
    while True:
        obs, reward, cost, terminated, truncated, info = env.step(policy.act(obs))
        total += reward
        departures += cost > 0
        if terminated or truncated:
            break
    returns.append(total)
    obs, _ = env.reset()
print(f"20 episodes of the trained policy: mean return {np.mean(returns):.3f}, {departures} steps with risk "
      "(off the lane)")
