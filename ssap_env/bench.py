"""Speed benchmark: ``python -m ssap_env.bench``.

Prints steps/s of ``gym.make("UnderactuatedPointing-v0")`` beside ``gym.make("Pendulum-v1")``
and env-steps/s of the native vector env at 1, 64, 1024 and 4096 copies, at a 0.1 s
control period and at the default period. Each figure is the best of ``--repeats``
timed runs (after a warm-up that also compiles the kernels), with random actions
drawn beforehand so that sampling is not timed.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import gymnasium as gym
import numpy as np

import ssap_env
from ssap_env.env import DEFAULT_CONTROL_PERIOD

ENV_ID = "UnderactuatedPointing-v0"


def _single_env_rate(env: gym.Env[Any, Any], steps: int, repeats: int) -> float:
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(steps, 2)).astype(np.float32)
    env.reset(seed=0)
    best = 0.0
    for _ in range(repeats + 1):  # first run is the warm-up
        t0 = time.perf_counter()
        for a in actions:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
        best = max(best, steps / (time.perf_counter() - t0))
    return best


def _vector_rate(num_envs: int, control_period: float, env_steps: int, repeats: int) -> float:
    env = gym.make_vec(ENV_ID, num_envs=num_envs, vectorization_mode="vector_entry_point",
                       control_period=control_period)
    env.reset(seed=0)
    steps = max(10, env_steps // num_envs)
    actions = np.random.default_rng(0).uniform(-1, 1, size=(8, num_envs, 2))
    best = 0.0
    for _ in range(repeats + 1):
        t0 = time.perf_counter()
        for k in range(steps):
            env.step(actions[k % 8])
        best = max(best, steps * num_envs / (time.perf_counter() - t0))
    env.close()
    return best


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000, help="single-env steps per timed run")
    parser.add_argument("--env-steps", type=int, default=2_000_000, help="vector env-steps per timed run")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per figure (best is kept)")
    args = parser.parse_args(argv)
    print(f"ssap_env {ssap_env.__version__}, numpy {np.__version__}, gymnasium {gym.__version__}")
    pendulum = _single_env_rate(gym.make("Pendulum-v1"), args.steps, args.repeats)
    print(f"{'Pendulum-v1':<44s} {pendulum:>12,.0f} steps/s")
    for period in sorted({0.1, DEFAULT_CONTROL_PERIOD}):
        env = gym.make(ENV_ID, control_period=period, max_episode_steps=round(1500 / period))
        rate = _single_env_rate(env, args.steps, args.repeats)
        print(f"{ENV_ID + f' (control period {period:g} s)':<44s} {rate:>12,.0f} steps/s "
              f"({rate / pendulum:.2f}x Pendulum-v1)")
    for period in sorted({0.1, DEFAULT_CONTROL_PERIOD}):
        for n in (1, 64, 1024, 4096):
            rate = _vector_rate(n, period, args.env_steps, args.repeats)
            print(f"{f'vector env, {n} envs, period {period:g} s':<44s} {rate:>12,.0f} env-steps/s")


if __name__ == "__main__":
    main()
