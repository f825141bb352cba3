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
  the tumble rate);
* realism fuzz: ``--realism-fuzz-steps`` env steps (default 10^6) of the vector env on its
  realistic path, each batch of copies with its own random parameters and random realism
  knobs (:func:`random_realism`: per-wheel friction with and without a Stribeck branch,
  torque-speed limits, torque noise, one-wheel and per-wheel faults, sensor and command
  delays, sensor noise, external torques, gravity gradient; a third of the batches a mixture of
  two or three such sets, each episode drawing one), short episodes (autoresets)
  and random actions in every action mode, observation layout, set of opt-in entries
  (``observation_extras``) and start distribution (the paper's, rest, near-target with a random
  range, or a mixture of the three): counts of non-finite values and observations outside the space.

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

from ssap_env.dynamics import MODES, propagate, total_momentum_inertial
from ssap_env.env import UnderactuatedPointingEnv
from ssap_env.layout import OBSERVATIONS
from ssap_env.observation_extras import EXTRAS
from ssap_env.params import SpacecraftParams
from ssap_env.realism.knobs import FAULTS, KNOWLEDGE, RPM, SHARED_KNOBS, Realism
from ssap_env.scenario import INITIAL_STATES
from ssap_env.vector_env import UnderactuatedPointingVectorEnv

__all__ = ["Episode", "FuzzReport", "fuzz", "long_horizon_drift", "main", "random_params", "run_episode",
           "random_realism", "realism_fuzz"]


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


def _wheel_values(rng: np.random.Generator, lo: float, hi: float) -> float | tuple[float, float]:
    """One value for both wheels or (half the time) one per wheel, uniform in [lo, hi]."""
    v = rng.uniform(lo, hi, 2)
    return float(v[0]) if rng.random() < 0.5 else (float(v[0]), float(v[1]))


def random_realism(rng: np.random.Generator, params: SpacecraftParams, time_limit: float) -> Realism:
    """Random realism knobs that the env accepts for ``params``: each model on half the time, wheel-level knobs one
    value or one per wheel, friction and the torque-speed limit within what holds |H| at rest (Realism.check)."""
    dt = params.integration_step
    speed = params.residual_momentum / params.wheel_inertia  # the fastest a wheel spins at rest, rad/s
    g = params.max_torque
    on = rng.random(12) < 0.5
    knobs: dict[str, Any] = {}
    if on[0]:
        knobs.update(star_tracker_noise_arcsec=rng.uniform(0, 60), gyro_noise_rad_s_sqrt_hz=rng.uniform(0, 1e-4),
                     gyro_bias_rad_s=rng.uniform(0, 1e-5), gyro_bias_walk_rad_s_sqrt_s=rng.uniform(0, 1e-6))
    if on[1]:
        knobs.update(sensor_delay_s=int(rng.integers(0, 7)) * dt, command_delay_s=int(rng.integers(0, 7)) * dt)
    if on[2]:  # up to 0.1 g_max each, with the torque-speed limit's 0.23 g_max left at rest: f_c + c_v Omega holds
        knobs.update(friction_coulomb_nm=_wheel_values(rng, 0, 0.1 * g),
                     friction_viscous_nms_rad=_wheel_values(rng, 0, 0.1 * g / speed),
                     friction_linear_speed_rad_s=_wheel_values(rng, 1e-5, 1e-1))
        if on[3]:
            fc = knobs["friction_coulomb_nm"]
            ratio = rng.uniform(1.0, 4.0, 2)
            knobs["friction_static_nm"] = (fc * ratio[0] if isinstance(fc, float)
                                           else (fc[0] * ratio[0], fc[1] * ratio[1]))
            knobs["friction_stribeck_speed_rad_s"] = _wheel_values(rng, 1e-3, 5.0)
    if on[4]:
        top = _wheel_values(rng, 1.3, 4.0)
        knobs["max_wheel_speed_rpm"] = (speed / RPM * top if isinstance(top, float)
                                        else (speed / RPM * top[0], speed / RPM * top[1]))
    if on[5]:
        knobs["torque_noise_nm"] = _wheel_values(rng, 0, 0.05 * g)
    if on[6]:
        knobs["external_torque_body_nm"] = tuple(rng.uniform(-1e-3, 1e-3, 3) * g)
    if on[7]:
        knobs["external_torque_inertial_nm"] = tuple(rng.uniform(-1e-3, 1e-3, 3) * g)
    if on[8]:
        knobs.update(gravity_gradient_altitude_km=rng.uniform(300, 2000), orbit_normal=tuple(rng.normal(size=3)))
    if on[9]:
        kinds = sorted(FAULTS)
        if on[10]:
            knobs["fault"] = (str(rng.choice(kinds)), str(rng.choice(kinds)))
        else:
            knobs["fault"] = str(rng.choice(kinds[1:] if kinds[0] == "none" else kinds))
            knobs["fault_wheel"] = None if rng.random() < 0.5 else int(rng.integers(2))
        start = rng.uniform(0, time_limit)
        knobs.update(fault_window_s=(start, rng.uniform(start, time_limit)),
                     fault_torque_fraction=_wheel_values(rng, 0, 0.99), fault_duration_s=_wheel_values(rng, dt, 100))
    if on[11]:
        knobs["parameter_knowledge"] = str(rng.choice(KNOWLEDGE))
    return Realism(**knobs)


def realism_fuzz(steps: int, *, seed: int = 0, copies: int = 100, batch_steps: int = 250) -> FuzzReport:
    """``steps`` env steps of the vector env on the realistic path (module doc), in batches of ``copies`` copies
    for ``batch_steps`` steps, each batch with random parameters, knobs, time limit (autoresets) and action mode."""
    rng = np.random.default_rng(seed)
    report = FuzzReport()
    t0 = time.perf_counter()
    while report.steps < steps:
        params = random_params(rng)
        time_limit = float(rng.uniform(20.0, 150.0))
        realism: Any = random_realism(rng, params, time_limit)
        if rng.random() < 0.3:  # a mixture: each episode draws one of 2-3 sets, which share the delays and knowledge
            shared = {k: getattr(realism, k) for k in SHARED_KNOBS}
            realism = [realism, *(random_realism(rng, params, time_limit).replace(**shared)
                                  for _ in range(int(rng.integers(1, 3))))]
        mode = str(rng.choice(sorted(MODES)))
        # the increment mode's step shapes too: the cube, or a linear share under it
        linear = float(rng.uniform(0.0, 1.0)) if mode == "increment" and rng.random() < 0.5 else 0.0
        # the observation layouts and the opt-in entries too: all of them must stay inside the space
        observation = str(rng.choice(sorted(OBSERVATIONS)))
        extras = [name for name in EXTRAS.names if rng.random() < 0.5]
        # and the start distributions: the paper's, rest, near-target ones, or a mixture of the three
        weights = rng.random(len(INITIAL_STATES))
        starts = [str(rng.choice(INITIAL_STATES)), {n: float(w) for n, w in zip(INITIAL_STATES, weights, strict=True)}]
        initial_state = starts[int(rng.random() < 0.3)]
        lo = float(rng.uniform(0.0, 10.0))
        env = UnderactuatedPointingVectorEnv(copies, params=params, action_mode=mode, increment_linear=linear,
                                             time_limit=time_limit, target="random", realism=realism,
                                             observation=observation, observation_extras=extras,
                                             initial_state=initial_state,
                                             near_target_deg=(lo, lo + float(rng.uniform(0.0, 10.0))))
        space = env.single_observation_space
        low, high = space.low, space.high  # type: ignore[attr-defined]
        obs, _ = env.reset(seed=int(rng.integers(2**31)))
        n = min(batch_steps, -(-(steps - report.steps) // copies))
        for a in rng.uniform(-1.5, 1.5, (n, copies, 2)):
            obs, reward, terminated, truncated, info = env.step(a)
            bad = ~(np.all(np.isfinite(obs), axis=1) & np.isfinite(reward))
            for v in info.values():
                if isinstance(v, np.ndarray) and v.dtype.kind == "f" and v.shape[:1] == (copies,):
                    bad |= ~np.all(np.isfinite(v.reshape(copies, -1)), axis=1)
            report.nonfinite += int(bad.sum())
            report.outside_space += int(np.sum(~(np.all((obs >= low) & (obs <= high), axis=1))
                                               | (obs.dtype != space.dtype)))
            report.episodes += int(np.sum(terminated | truncated))
        report.steps += n * copies
        env.close()
    report.wall_s = time.perf_counter() - t0
    return report


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m ssap_env.tools.reliability",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--horizon", type=float, default=100_000.0, help="free-motion horizon, s")
    parser.add_argument("--fuzz-steps", type=int, default=1_000_000, help="env steps of the fuzz")
    parser.add_argument("--episode-steps", type=int, default=2500, help="steps per fuzz episode")
    parser.add_argument("--realism-fuzz-steps", type=int, default=1_000_000,
                        help="env steps of the realism fuzz (0: skip it)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if args.realism_fuzz_steps < 0:
        parser.error(f"--realism-fuzz-steps must be >= 0, got {args.realism_fuzz_steps}")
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
    if args.realism_fuzz_steps:
        r = realism_fuzz(args.realism_fuzz_steps, seed=args.seed)
        print(f"realism fuzz: {r.steps:,} env steps (vector env, random parameters and realism knobs per batch of "
              f"100 copies: per-wheel friction and Stribeck, faults, delays, noise, disturbances, start "
              f"distributions, increment step shapes; {r.episodes:,} "
              f"episode ends; seed "
              f"{args.seed}, {r.wall_s:.0f} s): non-finite {r.nonfinite}, outside the observation space "
              f"{r.outside_space}")


if __name__ == "__main__":
    main()
