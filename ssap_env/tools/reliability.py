"""Reliability figures: ``python -m ssap_env.tools.reliability``.

Two measurements, printed as a table (the README's reliability section quotes it):

* long horizon: ``--horizon`` s (default 100,000) of free motion from a tumbling state,
  integrated at the default 50 ms step: relative drift of |H| and the worst quaternion
  norm error along the way;
* fuzz: ``--fuzz-steps`` env steps (default 10^6) over random spacecraft parameters,
  random initial states (attitude, wheel momenta, |H|), both action modes and random
  actions inside and outside [-1, 1], split in episodes of ``--episode-steps``: counts
  of non-finite values, observations outside the space, and the worst relative |H|
  drift over an episode, with the same episode rerun at half the integration step
  (the drift is RK4 truncation error when it shrinks by ~2^4 or more; it grows with
  the tumble rate).

The property-based version of the fuzz (hypothesis, shrinking to a minimal failing
example) is ``tests/test_fuzz.py``; this command gives the figures.
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ssap_env.dynamics import propagate, total_momentum_inertial
from ssap_env.env import UnderactuatedPointingEnv
from ssap_env.params import SpacecraftParams

__all__ = ["Episode", "FuzzReport", "fuzz", "long_horizon_drift", "main", "random_params", "run_episode"]


def long_horizon_drift(horizon_s: float = 100_000.0, chunk_s: float = 1000.0) -> dict[str, float]:
    """Free motion (zero torque) for ``horizon_s``: |H| relative drift and worst | |q| - 1 |."""
    p = SpacecraftParams()
    row = p.as_row()
    x: NDArray[np.float64] = np.array([[0.5, 0.5, 0.5, 0.5, 0.05, 0.04, -0.06, -0.5, 0.6]])
    h0 = float(np.linalg.norm(total_momentum_inertial(x, row)[0]))
    worst_norm = 0.0
    for _ in range(max(1, round(horizon_s / chunk_s))):
        x, _ = propagate(x, np.zeros((1, 2)), row, chunk_s, mode="torque")
        worst_norm = max(worst_norm, abs(float(np.linalg.norm(x[0, 0:4])) - 1.0))
    drift = abs(float(np.linalg.norm(total_momentum_inertial(x, row)[0])) - h0) / h0
    return {"horizon_s": horizon_s, "momentum_drift": drift, "quaternion_norm_error": worst_norm}


def random_params(rng: np.random.Generator) -> SpacecraftParams:
    """Parameters drawn over the ranges the fuzz covers (a rigid body, every limit positive)."""
    while True:
        j = rng.uniform(6.0, 12.0, 3)
        if np.all(2 * j <= j.sum()):  # triangle inequality: a physical body
            break
    h_max = float(rng.uniform(0.5, 4.0))
    return SpacecraftParams(inertia=(float(j[0]), float(j[1]), float(j[2])), max_torque=float(rng.uniform(1e-3, 0.2)),
                            max_wheel_momentum=h_max, residual_momentum=float(rng.uniform(1e-3, 0.95)) * h_max)


@dataclass
class FuzzReport:
    """Counts over a fuzz campaign (all zero means no failure)."""

    steps: int = 0
    episodes: int = 0
    nonfinite: int = 0
    outside_space: int = 0
    worst_momentum_drift: float = 0.0
    #: the worst episode rerun at half the integration step: its drift then (RK4: ~1/16 or less)
    worst_drift_half_step: float = 0.0
    wall_s: float = 0.0


@dataclass(frozen=True)
class Episode:
    """One fuzz episode: everything needed to replay it."""

    params: SpacecraftParams
    action_mode: str
    options: dict[str, Any]
    seed: int
    actions: NDArray[np.float64]

    @classmethod
    def draw(cls, rng: np.random.Generator, steps: int) -> Episode:
        """Random parameters, mode, state (any attitude, wheel momenta in [-h_max, h_max]; the rates
        follow from |H| = H0 along N3) and actions in [-1.5, 1.5] (outside [-1, 1]: clipped, flagged)."""
        params = random_params(rng)
        mode = str(rng.choice(["momentum", "torque"]))
        options = {"attitude": rng.normal(size=4),
                   "wheel_momentum": rng.uniform(-1.0, 1.0, 2) * params.max_wheel_momentum}
        return cls(params, mode, options, int(rng.integers(2**31)), rng.uniform(-1.5, 1.5, (steps, 2)))


def _finite(info: dict[str, Any]) -> bool:
    return all(np.all(np.isfinite(v)) for v in info.values() if isinstance(v, (float, np.ndarray)))


def run_episode(ep: Episode, integration_step: float | None = None) -> tuple[int, int, float]:
    """Step ``ep`` through the env: (non-finite steps, observations outside the space, |H| relative drift).

    The drift is measured up to the first success (random actions rarely get there; the
    episode then continues from a new reset and is checked for finiteness only).
    """
    params = ep.params if integration_step is None else replace(ep.params, integration_step=integration_step)
    env = UnderactuatedPointingEnv(params=params, action_mode=ep.action_mode, target="random")
    env.reset(seed=ep.seed, options=ep.options)
    h_start = float(np.linalg.norm(total_momentum_inertial(env.state, params.as_row())))
    nonfinite = outside = 0
    drift: float | None = None
    for a in ep.actions:
        obs, reward, terminated, _, info = env.step(a)
        nonfinite += int(not (math.isfinite(reward) and np.all(np.isfinite(obs)) and _finite(info)))
        outside += int(not env.observation_space.contains(obs))
        if terminated:
            if drift is None:
                drift = _drift(env, params, h_start)
            env.reset()
    return nonfinite, outside, _drift(env, params, h_start) if drift is None else drift


def _drift(env: UnderactuatedPointingEnv, params: SpacecraftParams, h_start: float) -> float:
    return abs(float(np.linalg.norm(total_momentum_inertial(env.state, params.as_row()))) - h_start) / h_start


def fuzz(steps: int, *, seed: int = 0, episode_steps: int = 2500) -> FuzzReport:
    """Run ``steps`` env steps of random episodes (:meth:`Episode.draw`); see the module doc."""
    rng = np.random.default_rng(seed)
    report = FuzzReport()
    worst: Episode | None = None
    t0 = time.perf_counter()
    while report.steps < steps:
        ep = Episode.draw(rng, min(episode_steps, steps - report.steps))
        nonfinite, outside, drift = run_episode(ep)
        report.steps += len(ep.actions)
        report.episodes += 1
        report.nonfinite += nonfinite
        report.outside_space += outside
        if worst is None or drift > report.worst_momentum_drift:
            worst, report.worst_momentum_drift = ep, drift
    if worst is not None:
        report.worst_drift_half_step = run_episode(worst, worst.params.integration_step / 2)[2]
    report.wall_s = time.perf_counter() - t0
    return report


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m ssap_env.tools.reliability",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--horizon", type=float, default=100_000.0, help="free-motion horizon, s")
    parser.add_argument("--fuzz-steps", type=int, default=1_000_000, help="env steps of the fuzz")
    parser.add_argument("--episode-steps", type=int, default=2500, help="steps per fuzz episode")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    for name in ("fuzz_steps", "episode_steps"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be a positive integer, got {getattr(args, name)}")
    if not (math.isfinite(args.horizon) and args.horizon > 0):
        parser.error(f"--horizon must be a positive time in s, got {args.horizon}")
    d = long_horizon_drift(args.horizon)
    print(f"long horizon ({d['horizon_s']:,.0f} s free motion, 50 ms RK4): |H| relative drift "
          f"{d['momentum_drift']:.2e} (target <= 1e-10), quaternion norm error {d['quaternion_norm_error']:.2e} "
          f"(target <= 1e-12)")
    r = fuzz(args.fuzz_steps, seed=args.seed, episode_steps=args.episode_steps)
    print(f"fuzz: {r.steps:,} env steps in {r.episodes:,} episodes (random parameters, states, modes, actions; "
          f"seed {args.seed}, {r.wall_s:.0f} s): non-finite {r.nonfinite}, outside the observation space "
          f"{r.outside_space}, worst |H| relative drift per episode {r.worst_momentum_drift:.1e} "
          f"({r.worst_drift_half_step:.1e} when rerun at half the integration step: RK4 truncation error)")


if __name__ == "__main__":
    main()
