"""A dipcontrol DLQR balances Gymnasium's own MuJoCo InvertedDoublePendulum-v5.

The parameters come from the env's MuJoCo model (dipcontrol.interop.mujoco.params_from_model), the
DLQR is designed at the env's period (0.05 s = timestep 0.01 s x frame_skip 5), and the adapter
maps the env's observation (MuJoCo's relative hinge angles as sines and cosines) onto
dipcontrol's state and the force onto the motor's ctrl (force / gear 500).

    python examples/gym_inverted_double_pendulum.py [--seeds 20]

Needs the gym extra: pip install 'dipcontrol[gym]'.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

from dipcontrol import DoublePendulumCart
from dipcontrol.control.state_feedback import DLQR
from dipcontrol.interop.gym import ControllerPolicy, InvertedDoublePendulumAdapter

#: DLQR weights (state order [x, xdot, theta1, theta1dot, theta2, theta2dot]; R in 1/N^2).
Q = [100, 10, 100, 10, 100, 10]
R = 0.01


def run(seeds: int = 20) -> list[dict[str, float]]:
    """One episode per seed 0 .. seeds-1; returns steps, return and peak force (N) of each."""
    env = gym.make("InvertedDoublePendulum-v5")
    adapter = InvertedDoublePendulumAdapter.from_env(env)
    linear = DoublePendulumCart(adapter.params).linearize()
    policy = ControllerPolicy(DLQR(linear, Q, R, adapter.dt), adapter, adapter.dt)
    results = []
    for seed in range(seeds):
        obs, _ = env.reset(seed=seed)
        policy.reset()
        steps, total, peak = 0, 0.0, 0.0
        done = False
        while not done:
            peak = max(peak, abs(policy.force(obs)))
            obs, reward, terminated, truncated, _ = env.step(policy(obs))
            steps, total = steps + 1, total + float(reward)
            done = terminated or truncated
        results.append({"seed": seed, "steps": steps, "return": total, "peak_force": peak,
                        "terminated": bool(terminated)})
    env.close()
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    args = parser.parse_args()
    results = run(args.seeds)
    for r in results:
        print(f"seed {r['seed']:2d}: {r['steps']:4d} steps, return {r['return']:8.1f}, "
              f"peak force {r['peak_force']:6.1f} N{' (terminated)' if r['terminated'] else ''}")
    full = sum(r["steps"] == 1000 and not r["terminated"] for r in results)
    print(f"{full} of {len(results)} episodes ran the full 1000 steps; "
          f"mean return {np.mean([r['return'] for r in results]):.1f}")


if __name__ == "__main__":
    main()
