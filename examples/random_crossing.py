"""How often do three vehicles collide at the intersection when nobody coordinates: at constant speed,
and with random accelerations (one decision a second, the learning preset's)? Then the same through
the vector environment, 64 copies stepped in C++. Run with
PYTHONPATH=build/release/python /usr/bin/python3 examples/random_crossing.py"""

import numpy as np

import kerb


def collision_rate(env, policy, episodes=200):
    collisions = 0
    for seed in range(episodes):
        obs, _ = env.reset(seed=seed)
        while True:
            obs, reward, cost, terminated, truncated, info = env.step(policy(obs))
            if terminated or truncated:
                collisions += info["collision"] > 0
                break
    return collisions / episodes


env = kerb.make("intersection")
env.action_space.seed(0)
print(f"constant speed: {collision_rate(env, lambda obs: np.zeros(3)):.1%} of the starts collide")
print(f"random accelerations: {collision_rate(env, lambda obs: env.action_space.sample()):.1%}")

vec = kerb.make_vec("intersection", 64)
obs, _ = vec.reset(seed=0)
costs = 0.0
for _ in range(1000):
    obs, rewards, cost, terminated, truncated, info = vec.step(np.zeros((64, 3)))
    costs += cost.sum()
print(f"64 copies at constant speed, 1000 decisions each: {costs / 50:.0f} collisions (risk 50 each)")
