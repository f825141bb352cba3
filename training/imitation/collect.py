"""Labelled states for imitation: ``python -m training.imitation.collect --episodes N --seed S --out DIR``.

Each episode starts from ``env.reset(seed=seed + i)`` of ``UnderactuatedPointing-v0`` with the
collection's keywords (default: torque mode at 0.1 s, the precision observation, 30 s of hold so that
the capture and the stay are in the data) and is flown to its end. At every step the expert
(:class:`baselines.policies.tracking.TrackingPolicy`, reading the standard entries every observation
layout starts with) gives its action, the label. Without ``--learner`` the expert's action is flown
(behaviour-cloning data); with ``--learner AGENT`` the learner's is, except on the steps where a draw
below ``--beta`` flies the expert's (DAgger: the expert labels the states the learner visits; its plan
re-plans when they leave it). ``--label-every K`` (with a learner) asks the expert only every K-th step
the learner flies (its clock still advances) while it still tracks a plan: a re-plan costs about 0.3 s, so
K > 1 spreads the same expert time over K times more states and episodes; after its hand-over to the LQR
(the final capture) every step is labelled, at no cost. ``--capture-deg D`` labels with the expert's own LQR
(its hand-over law) whenever the attitude error is below D deg, instead of its minimum-time re-plans, whose
bang-bang answers near the target a network at 0.1 s cannot follow (:class:`CaptureExpert`). ``--perturb-every
K`` (no learner) pushes the expert every K-th step with noise it did not choose and records its own action there,
so that its answers from states beside its trajectories (one re-plan per push) are in the data. ``--label-band LO
HI`` (with a learner) asks the expert only while the attitude error is in [LO, HI) deg, and there always for the
minimum-time answer from the learner's own state (:class:`ReplanExpert`: a warm re-plan at every label, a fresh
plan when the last one has run out): DAgger labels for a capture network, where the tracking expert itself would
fly a stale plan open loop or its LQR. ``--label-warm-start learner`` warm starts each of those solves from the
learner's own flight from that state instead (:class:`RouteExpert`: the local optimum next to the learner's route).

Output ``DIR``: ``collect.json`` (the settings; a rerun with other settings is refused),
``episodes/episode_NNNNNNN.npz`` (per start index: ``obs`` float32 (T, n), ``label`` and ``flown``
float32 (T, 2), ``success``, ``t_f_s``, ``expert_wall_s``, ``replans``), written atomically so that a
rerun (``--resume`` is implied) skips the finished episodes, then ``summary.json`` and ``report.md``.
Episodes run in ``--workers`` processes, one numba and one torch thread each.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ssap_env.files import atomic_write, atomic_write_text

__all__ = ["CollectOptions", "DEFAULT_ENV_KWARGS", "HELD_OUT", "PERTURB_PHASES", "WARM_STARTS", "RouteExpert",
           "collect", "run_episode",
           "load_episodes", "main"]

ENV_ID = "UnderactuatedPointing-v0"
#: the learner's interface: torque at 0.1 s (the expert's), the precision entries, a 30 s hold
DEFAULT_ENV_KWARGS: dict[str, Any] = {"action_mode": "torque", "control_period": 0.1, "observation": "precision",
                                      "hold_time": 30.0}
#: the comparison's held-out starts (``training.compare --episodes 1000 --seed 12345``): (first seed, count)
HELD_OUT = (12345, 1000)
#: when ``--perturb-every`` pushes: from the start, or once the expert has handed over to its LQR
PERTURB_PHASES = ("all", "capture")
#: what a banded label's solve is warm started from: the expert's last plan, or the learner's own flight
WARM_STARTS = ("expert", "learner")


@dataclass(frozen=True)
class CollectOptions:
    """What one collection flies (the part of ``collect.json`` a resumed run must match).

    Attributes:
        episodes: number of starts (>= 1).
        seed: first start's seed; episode i starts from ``env.reset(seed=seed + i)``.
        env_kwargs: keywords of ``UnderactuatedPointing-v0`` (action mode torque: the expert's).
        time_limit_s: episode time limit, s (> 0).
        learner: agent folder or shipped name that flies (DAgger), or None (the expert flies).
        beta: with a learner, probability per step that the expert's action is flown, in [0, 1].
        label_every: with a learner, the expert labels every ``label_every``-th step the learner flies while
            it tracks a plan (and every step it flies itself, and every step after its hand-over to the LQR);
            the others are not recorded (>= 1; 1: every step).
        capture_deg: the expert's LQR labels (and, without a learner, flies) every state inside this attitude
            error, deg (> 0), or None (the tracking expert as it is): without a learner the data's capture is
            then the LQR's from capture_deg on, one law wherever the learner will meet it.
        perturb_every: without a learner, every ``perturb_every``-th step (>= 2; 0: never) flies the expert's
            action plus Gaussian noise of ``perturb_std`` (clipped to the bounds) while the label stays the
            expert's: the expert then answers from the state it was pushed to (a re-plan, or its LQR after the
            hand-over), so the data holds the optimal answers around its own trajectories (DART-style noise,
            one re-plan per push instead of one per learner step).
        perturb_std: the push's standard deviation, in units of g_max (> 0).
        perturb_phase: ``"all"`` (pushes from the first step on) or ``"capture"`` (only once the expert has
            handed over to its LQR: its answers there are the hold law's, free, and a push in its last plan
            seconds is not met by a re-plan but flown open loop).
        label_band_deg: with a learner, (LO, HI): the expert labels only the steps whose attitude error is in
            [LO, HI) deg (every ``label_every``-th of them), each with its minimum-time answer from that state
            (:class:`ReplanExpert`), 0 <= LO < HI <= 180; None: the tracking expert as it is.
        label_warm_start: with ``label_band_deg``, what each banded label's minimum-time solve starts from:
            ``"expert"`` (the expert's own last plan, :class:`ReplanExpert`) or ``"learner"`` (the learner's own
            flight from that state to its entry into the criterion, :class:`RouteExpert`: the label corrects the
            route the learner flies instead of answering with whichever route the expert's plan converges to).
    """

    episodes: int
    seed: int
    env_kwargs: dict[str, Any] = field(default_factory=lambda: dict(DEFAULT_ENV_KWARGS))
    time_limit_s: float = 300.0
    learner: str | None = None
    beta: float = 0.0
    label_every: int = 1
    capture_deg: float | None = None
    perturb_every: int = 0
    perturb_std: float = 0.5
    perturb_phase: str = "all"
    label_band_deg: tuple[float, float] | None = None
    label_warm_start: str = "expert"

    def __post_init__(self) -> None:
        if isinstance(self.episodes, bool) or not isinstance(self.episodes, int) or self.episodes < 1:
            raise ValueError(f"episodes must be an integer >= 1, got {self.episodes!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")
        if not (isinstance(self.time_limit_s, (int, float)) and math.isfinite(self.time_limit_s)
                and self.time_limit_s > 0):
            raise ValueError(f"time_limit_s must be a finite time > 0 s, got {self.time_limit_s!r}")
        if not (isinstance(self.beta, (int, float)) and 0.0 <= self.beta <= 1.0):
            raise ValueError(f"beta must be in [0, 1], got {self.beta!r}")
        if isinstance(self.label_every, bool) or not isinstance(self.label_every, int) or self.label_every < 1:
            raise ValueError(f"label_every must be an integer >= 1, got {self.label_every!r}")
        if self.capture_deg is not None and not (math.isfinite(self.capture_deg) and self.capture_deg > 0):
            raise ValueError(f"capture_deg must be a finite angle > 0 deg or None, got {self.capture_deg!r}")
        if (isinstance(self.perturb_every, bool) or not isinstance(self.perturb_every, int)
                or not (self.perturb_every == 0 or self.perturb_every >= 2)):
            raise ValueError(f"perturb_every must be 0 (off) or an integer >= 2, got {self.perturb_every!r}")
        if self.perturb_every and self.learner is not None:
            raise ValueError("perturb_every needs the expert to fly: it cannot be combined with a learner")
        if not (isinstance(self.perturb_std, (int, float)) and math.isfinite(self.perturb_std)
                and self.perturb_std > 0):
            raise ValueError(f"perturb_std must be a finite standard deviation > 0 (of g_max), got "
                             f"{self.perturb_std!r}")
        if self.perturb_phase not in PERTURB_PHASES:
            raise ValueError(f"perturb_phase must be one of {PERTURB_PHASES}, got {self.perturb_phase!r}")
        if self.label_band_deg is not None:
            band = self.label_band_deg
            if not (isinstance(band, (tuple, list)) and len(band) == 2
                    and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                            for v in band) and 0 <= band[0] < band[1] <= 180):
                raise ValueError(f"label_band_deg must be two angles (LO, HI) with 0 <= LO < HI <= 180 deg, got "
                                 f"{band!r}")
            if self.learner is None:
                raise ValueError("label_band_deg labels the learner's states: it needs a learner")
            if self.capture_deg is not None:
                raise ValueError("label_band_deg asks for minimum-time labels: it cannot be combined with "
                                 "capture_deg (the LQR's)")
            object.__setattr__(self, "label_band_deg", (float(band[0]), float(band[1])))
        if self.label_warm_start not in WARM_STARTS:
            raise ValueError(f"label_warm_start must be one of {WARM_STARTS}, got {self.label_warm_start!r}")
        if self.label_warm_start != "expert" and self.label_band_deg is None:
            raise ValueError("label_warm_start='learner' warm starts the banded labels: it needs label_band_deg")
        if self.env_kwargs.get("action_mode", "momentum") != "torque":
            raise ValueError("env_kwargs must have action_mode='torque' (the expert's interface), got "
                             f"{self.env_kwargs.get('action_mode', 'momentum')!r}")

    def overlaps_held_out(self) -> bool:
        first, count = HELD_OUT
        return self.seed < first + count and first < self.seed + self.episodes


Expert = Callable[[Any], Any]


def _tracking_expert(env: Any) -> Any:
    from baselines.policies.tracking import TrackingPolicy

    return TrackingPolicy(env)


class ReplanExpert:
    """The tracking expert answering each state it is asked about with the minimum-time control from there: it
    re-plans (warm, from its last plan) at every label however close the state is to its plan and however little
    plan time is left, and plans afresh (both rest attitudes) when it has no plan or its last one has run out,
    where the tracking expert would hand over to its LQR. Its clock runs on between labels."""

    def __init__(self, env: Any) -> None:
        from baselines.policies.tracking import TrackingOptions, TrackingPolicy

        # any deviation re-plans: a learner's state is never on the expert's plan
        self.tracking = TrackingPolicy(env, TrackingOptions(replan_angle_deg=1e-9, replan_rate_deg_s=1e-9,
                                                            min_replan_horizon=0.0))
        self.fresh = 0

    @property
    def stats(self) -> dict[str, Any]:
        return {**self.tracking.stats, "fresh_plans": self.fresh}

    def reset(self) -> None:
        self.tracking.reset()
        self.fresh = 0

    def skip_step(self) -> None:
        self.tracking._time += self.tracking.period

    def cheap(self, obs: Any) -> bool:
        return False  # every label is a solve

    def _restart(self) -> None:
        replans = self.tracking.stats["replans"]
        self.tracking.reset()
        self.tracking.stats["replans"] = replans
        self.fresh += 1

    def predict(self, obs: Any) -> tuple[NDArray[np.float32], None]:
        t = self.tracking
        if t._gain is not None:  # the last plan ran out and the LQR took over: plan again from here
            self._restart()
        action, _ = t.predict(obs)
        if t._gain is not None:  # this plan ran out now
            self._restart()
            action, _ = t.predict(obs)
        return np.asarray(action, dtype=np.float32), None


class RouteExpert:
    """The minimum-time answer from the learner's state along the learner's own route: a copy of the env is flown
    by the learner from this state to its entry into the criterion, and that flight (its states on the solve's
    grid, its torques averaged per interval) warm starts the minimum-time solve to the rest attitude the flight
    ends nearer. IPOPT then converges to the local optimum next to the route the learner has committed to, so the
    label corrects that route; a :class:`ReplanExpert`'s label may belong to another route (its own plan's).
    When the learner's flight does not enter within ``horizon_s`` or the solve fails, a fresh plan (both rest
    attitudes, the tracking expert's first plan) gives the label (counted in ``stats["route_fallbacks"]``).
    Reads the full observation (the learner's layout); keeps no plan between labels."""

    full_observation = True

    def __init__(self, env: Any, learner: Any, horizon_s: float = 300.0) -> None:
        from baselines.policies.tracking import TrackingPolicy

        self.env, self.learner, self.horizon_s = env, learner, float(horizon_s)
        self.tracking = TrackingPolicy(env)
        self.reset()

    @property
    def stats(self) -> dict[str, Any]:
        return {"replans": self.solves, "route_fallbacks": self.fallbacks}

    def reset(self) -> None:
        self.solves = self.fallbacks = 0

    def skip_step(self) -> None:
        pass  # no clock: every label is solved from its own state

    def cheap(self, obs: Any) -> bool:
        return False

    def route(self, obs: Any) -> tuple[NDArray[np.float64], NDArray[np.float64], bool]:
        """The learner's flight from the env's current state (observation ``obs``): states (K + 1, 9) in the
        target frame at the step ends, torques (K, 2) N m, and whether it entered the criterion."""
        import copy

        from baselines.policies.tracking import decode_observation
        from ssap_env.layout import OBS_SIZE

        t = self.tracking
        sim = copy.deepcopy(self.env)  # the env's state now; the episode's env is not touched
        d = decode_observation(obs[:OBS_SIZE], t.nominal, t.w_scale)
        xs, gs, entered = [d["x"]], [], False
        o = np.asarray(obs, dtype=np.float32)
        for _ in range(int(math.ceil(self.horizon_s / t.period - 1e-9))):
            a = np.clip(np.asarray(self.learner.predict(o)[0], dtype=np.float64).reshape(2), -1.0, 1.0)
            o, _, terminated, truncated, info = sim.step(a.astype(np.float32))
            x = decode_observation(o[:OBS_SIZE], t.nominal, t.w_scale)["x"]
            if np.dot(x[:4], xs[-1][:4]) < 0:  # one quaternion sign along the flight (a guess is interpolated)
                x[:4] = -x[:4]
            xs.append(x)
            gs.append(a * d["params"].max_torque)
            if info["in_criterion"]:
                entered = True
                break
            if terminated or truncated:
                break
        return np.array(xs), np.array(gs).reshape(-1, 2), entered

    def predict(self, obs: Any) -> tuple[NDArray[np.float32], None]:
        from baselines.optimal.solve import solve_to_attitude
        from baselines.policies.tracking import average_torque, decode_observation
        from ssap_env.attitude import quat_error_angle
        from ssap_env.geometry import rest_attitudes
        from ssap_env.layout import OBS_SIZE

        t = self.tracking
        d = decode_observation(obs[:OBS_SIZE], t.nominal, t.w_scale)
        g_max = d["params"].max_torque
        xs, gs, entered = self.route(obs)
        best = None
        if entered and len(gs):
            total = len(gs) * t.period
            n = t.options.replan.intervals
            grid = np.linspace(0.0, total, n + 1)
            steps = np.arange(len(xs)) * t.period
            nodes = np.stack([np.interp(grid, steps, xs[:, j]) for j in range(xs.shape[1])], axis=1)
            nodes[:, :4] /= np.linalg.norm(nodes[:, :4], axis=1, keepdims=True)
            nodes[0] = d["x"]
            g = np.stack([average_torque(gs, total, grid[k], grid[k + 1]) for k in range(n)])
            geo = rest_attitudes(d["sigma"], [0.0, 0.0, d["h0"]], d["target"])
            rest = int(np.argmin([float(quat_error_angle(xs[-1][:4], geo.quat[0, k])) for k in range(2)]))
            man = solve_to_attitude(d["x"], geo.quat[0, rest], d["params"], t.options.replan,
                                    guesses=[("learner", (total, nodes, g))])
            self.solves += 1
            best = man.best
        if best is None:  # no route to warm start from, or no convergence from it: a fresh plan's answer
            self.fallbacks += 1
            t.reset()
            action, _ = t.predict(obs[:OBS_SIZE])
            return np.asarray(action, dtype=np.float32), None
        a = np.clip(average_torque(best.g, best.t, 0.0, t.period) / g_max, -1.0, 1.0)
        return a.astype(np.float32), None


class CaptureExpert:
    """The tracking expert, but its LQR (the law it hands over to at its plan's end) whenever the attitude
    error to the nearer rest attitude is below ``capture_deg``; its plan clock runs on meanwhile."""

    def __init__(self, env: Any, capture_deg: float) -> None:
        from baselines.policies.tracking import TrackingPolicy

        self.tracking = TrackingPolicy(env)
        self.capture_rad = math.radians(capture_deg)

    @property
    def stats(self) -> dict[str, Any]:
        return self.tracking.stats

    def reset(self) -> None:
        self.tracking.reset()

    def skip_step(self) -> None:
        self.tracking._time += self.tracking.period

    def _captured(self, obs: Any) -> bool:
        # _geo: set by the first plan
        return _attitude_error_rad(obs) < self.capture_rad and hasattr(self.tracking, "_geo")

    def cheap(self, obs: Any) -> bool:
        """Whether this step's label costs no solve (the LQR's)."""
        t = self.tracking
        return self._captured(obs) or (t._plan is None and t._gain is not None)

    def predict(self, obs: Any) -> tuple[NDArray[np.float32], None]:
        from baselines.policies.tracking import decode_observation

        t = self.tracking
        if not self._captured(obs):
            action, _ = t.predict(obs)
            return np.asarray(action, dtype=np.float32), None
        d = decode_observation(np.asarray(obs, dtype=np.float64).reshape(-1), t.nominal, t.w_scale)
        g = t._lqr_torque(d)
        t._time += t.period
        return np.clip(g / d["params"].max_torque, -1.0, 1.0).astype(np.float32), None


def run_episode(index: int, options: CollectOptions, make_expert: Expert = _tracking_expert) -> dict[str, Any]:
    """Fly start ``index`` (seed ``options.seed + index``); the labelled steps and the outcome."""
    import gymnasium as gym

    import ssap_env  # noqa: F401  (registers the ids)
    from ssap_env.layout import OBS_SIZE

    period = float(options.env_kwargs.get("control_period", 0.5))
    env = gym.make(ENV_ID, max_episode_steps=int(math.ceil(options.time_limit_s / period - 1e-9)),
                   **options.env_kwargs)
    learner = None
    if options.learner is not None:
        from training.loading import load_agent

        learner = load_agent(options.learner)
    if options.capture_deg is not None and make_expert is _tracking_expert:
        expert: Any = CaptureExpert(env, options.capture_deg)
    elif options.label_band_deg is not None and make_expert is _tracking_expert:
        expert = (RouteExpert(env, learner, options.time_limit_s) if options.label_warm_start == "learner"
                  else ReplanExpert(env))
    else:
        expert = make_expert(env)
    rng = np.random.default_rng([options.seed, index])  # the per-step draws of who flies
    obs, info = env.reset(seed=options.seed + index)
    if hasattr(expert, "reset"):
        expert.reset()
    rows: dict[str, list[NDArray[np.float32]]] = {"obs": [], "label": [], "flown": []}
    done, start = False, time.perf_counter()
    expert_wall = 0.0
    step = 0
    while not done:
        expert_flies = learner is None or rng.random() < options.beta
        # after the tracking expert's hand-over to its LQR (stats["handover_time"] set) a label costs nothing
        cheap = (expert.cheap(obs[:OBS_SIZE]) if hasattr(expert, "cheap")
                 else math.isfinite(getattr(expert, "stats", {}).get("handover_time", math.nan)))
        if expert_flies or cheap or (step % options.label_every == 0 and _in_band(obs, options.label_band_deg)):
            t0 = time.perf_counter()
            # every layout starts with the standard entries; a route expert also flies the learner's layout
            label, _ = expert.predict(obs if getattr(expert, "full_observation", False) else obs[:OBS_SIZE])
            expert_wall += time.perf_counter() - t0
            label = np.asarray(label, dtype=np.float32).reshape(2)
            if expert_flies:
                flown = label
                if (options.perturb_every and step > 0 and step % options.perturb_every == 0
                        and (options.perturb_phase == "all" or cheap)):
                    push = options.perturb_std * rng.standard_normal(2)
                    flown = np.clip(label + push, -1.0, 1.0).astype(np.float32)
            else:
                assert learner is not None
                flown = np.asarray(learner.predict(obs)[0], dtype=np.float32).reshape(2)
            rows["obs"].append(np.asarray(obs, dtype=np.float32))
            rows["label"].append(label)
            rows["flown"].append(flown)
        else:  # an unlabelled step: the expert's clock (its plan's time) moves on all the same
            assert learner is not None
            flown = np.asarray(learner.predict(obs)[0], dtype=np.float32).reshape(2)
            _skip_step(expert)
        step += 1
        obs, _, terminated, truncated, info = env.step(flown)
        done = bool(terminated or truncated)
    env.close()
    success = bool(info["is_success"])
    stats = getattr(expert, "stats", {})
    return {"index": index, "obs": np.stack(rows["obs"]), "label": np.stack(rows["label"]),
            "flown": np.stack(rows["flown"]), "success": success,
            "t_f_s": float(info["time"]) if success else math.nan, "expert_wall_s": expert_wall,
            "wall_s": time.perf_counter() - start, "replans": int(stats.get("replans", 0))}


def _attitude_error_rad(obs: Any) -> float:
    """The attitude error to the nearer rest attitude, rad, from the standard entries every layout starts with."""
    from ssap_env.layout import OBS

    return float(np.asarray(obs).reshape(-1)[OBS["attitude_error"]][0]) * math.pi


def _in_band(obs: Any, band: tuple[float, float] | None) -> bool:
    """Whether the attitude error is in [LO, HI) deg (always, without a band)."""
    return band is None or band[0] <= math.degrees(_attitude_error_rad(obs)) < band[1]


def _skip_step(expert: Any) -> None:
    """Advance an expert's clock by one control period without asking it (a tracking expert's plan time)."""
    if hasattr(expert, "skip_step"):
        expert.skip_step()
    elif hasattr(expert, "_time") and hasattr(expert, "period"):  # baselines.policies.tracking.TrackingPolicy
        expert._time += expert.period


def _shard(out: Path, index: int) -> Path:
    return out / "episodes" / f"episode_{index:07d}.npz"


def _write_shard(path: Path, episode: dict[str, Any]) -> None:
    arrays = {k: np.asarray(v) for k, v in episode.items()}

    def write(tmp: str) -> None:
        with open(tmp, "wb") as f:  # a file object: np.savez would append .npz to a temporary name
            np.savez_compressed(f, **arrays)  # type: ignore[arg-type]  # numpy's stub types **kwds as bool

    atomic_write(path, write)


def _worker_init() -> None:
    import numba
    import torch

    numba.set_num_threads(1)
    torch.set_num_threads(1)


def _run_and_write(index: int, options: CollectOptions, out: str) -> dict[str, Any]:
    episode = run_episode(index, options)
    _write_shard(_shard(Path(out), index), episode)
    return {k: v for k, v in episode.items() if not isinstance(v, np.ndarray)}


def collect(options: CollectOptions, out: Path, *, workers: int = 1, make_expert: Expert | None = None,
            progress: Callable[[int], Any] | None = None) -> dict[str, Any]:
    """Run the missing episodes of ``options`` into ``out``; the summary (also ``summary.json``).

    ``make_expert`` (in this process, ``workers`` ignored) replaces the tracking expert: tests use a cheap one.
    """
    out.mkdir(parents=True, exist_ok=True)
    settings = json.loads(json.dumps({"env_id": ENV_ID, **asdict(options)}))  # as collect.json holds them
    manifest = out / "collect.json"
    if manifest.exists():
        old = json.loads(manifest.read_text())
        mine = {k: v for k, v in old.items() if k in settings and k != "episodes"}
        # a key a collection from before it was added does not hold matches at its default
        defaults = json.loads(json.dumps(asdict(CollectOptions(episodes=1, seed=0))))
        ours = {k: v for k, v in settings.items() if k != "episodes" and (k in old or v != defaults.get(k))}
        if mine != ours:
            raise ValueError(f"{out} holds a collection with other settings ({manifest}: {mine}); "
                             "use another --out")
    atomic_write_text(manifest, json.dumps(settings, indent=1) + "\n")
    if options.learner is not None:
        _record_learner(options.learner, out)
    todo = [i for i in range(options.episodes) if not _shard(out, i).exists()]
    t0 = time.perf_counter()
    if make_expert is not None or workers == 1:
        for i in todo:
            episode = run_episode(i, options, make_expert or _tracking_expert)
            _write_shard(_shard(out, i), episode)
            if progress is not None:
                progress(1)
    else:
        import multiprocessing as mp

        with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=_worker_init) as pool:
            futures = [pool.submit(_run_and_write, i, options, str(out)) for i in todo]
            for f in as_completed(futures):
                f.result()
                if progress is not None:
                    progress(1)
    wall = time.perf_counter() - t0
    summary = summarize(out, options)
    summary.update(ran=len(todo), wall_time_s=wall, workers=workers)
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=1) + "\n")
    atomic_write_text(out / "report.md", report(summary))
    return summary


def _record_learner(learner: str, out: Path) -> None:
    """Freeze who flies this collection (``learner.json``: the learner's command, time, commit and pipeline), once:
    its folder may later hold another agent, even one built from this collection."""
    from training.imitation.gated import LEARNER_RECORD, learner_record

    record, card = out / LEARNER_RECORD, Path(learner) / "card.json"
    if record.exists() or not card.is_file():
        return
    atomic_write_text(record, json.dumps({"learner": learner, **learner_record(json.loads(card.read_text()))},
                                         indent=1) + "\n")


def load_episodes(folders: list[Path]) -> dict[str, Any]:
    """Every shard of the collections in ``folders``: stacked ``obs``, ``label`` and the per-episode outcomes."""
    obs, label, episodes = [], [], []
    for folder in folders:
        paths = sorted((folder / "episodes").glob("episode_*.npz"))
        if not paths:
            raise FileNotFoundError(f"{folder}: no episodes/episode_*.npz (run python -m training.imitation.collect)")
        for p in paths:
            with np.load(p) as z:
                obs.append(z["obs"])
                label.append(z["label"])
                episodes.append({"folder": str(folder), "index": int(z["index"]), "steps": len(z["obs"]),
                                 "success": bool(z["success"]), "t_f_s": float(z["t_f_s"]),
                                 "expert_wall_s": float(z["expert_wall_s"])})
    return {"obs": np.concatenate(obs), "label": np.concatenate(label), "episodes": episodes}


def summarize(out: Path, options: CollectOptions) -> dict[str, Any]:
    data = load_episodes([out])
    eps = data["episodes"]
    t_f = np.array([e["t_f_s"] for e in eps])
    ok = np.isfinite(t_f)
    return {"settings": {"env_id": ENV_ID, **asdict(options)}, "episodes": len(eps), "steps": int(len(data["obs"])),
            "success": float(ok.mean()), "t_f_s_median": float(np.median(t_f[ok])) if ok.any() else math.nan,
            "expert_wall_s_per_episode": float(np.median([e["expert_wall_s"] for e in eps]))}


def report(summary: dict[str, Any]) -> str:
    s = summary["settings"]
    who = f"learner `{s['learner']}` (beta {s['beta']:g})" if s["learner"] else "the tracking expert"
    if s.get("capture_deg") is not None:
        who += f" (its LQR inside {s['capture_deg']:g} deg)"
    if s.get("label_band_deg") is not None:
        how = ("warm started from the learner's own flight" if s.get("label_warm_start") == "learner"
               else "re-planned")
        who += f" (labels inside [{s['label_band_deg'][0]:g}, {s['label_band_deg'][1]:g}) deg only, {how})"
    if s.get("perturb_every"):
        who += (f", pushed every {s['perturb_every']} steps (std {s['perturb_std']:g} g_max, "
                f"{s.get('perturb_phase', 'all')} phase)")
    return (f"# Imitation data\n\n{summary['episodes']} episodes (seeds {s['seed']}-{s['seed'] + s['episodes'] - 1}, "
            f"{s['env_id']}, {s['env_kwargs']}), flown by {who}, labelled by the tracking expert: "
            f"{summary['steps']:,} labelled steps; success {100 * summary['success']:.1f} %, t_f median "
            f"{summary['t_f_s_median']:.1f} s; expert wall time {summary['expert_wall_s_per_episode']:.2f} s per "
            f"episode (median); this run: {summary['ran']} episodes in {summary['wall_time_s']:.0f} s on "
            f"{summary['workers']} worker(s).\n")


def main(argv: list[str] | None = None) -> int:
    from training.config import ConfigError, parse_env_kwargs

    parser = argparse.ArgumentParser(prog="python -m training.imitation.collect", description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, required=True, help="starts (>= 1)")
    parser.add_argument("--seed", type=int, required=True, help="first start's seed (>= 0)")
    parser.add_argument("--out", type=Path, required=True, help="output folder (rerun to resume)")
    parser.add_argument("--workers", type=int, default=1, help=f"processes, 1 to {os.cpu_count()}")
    parser.add_argument("--learner", default=None, help="agent that flies (DAgger); default: the expert flies")
    parser.add_argument("--beta", type=float, default=0.0, help="with --learner: probability per step that the "
                        "expert flies, in [0, 1]")
    parser.add_argument("--label-every", type=int, default=1, help="with --learner: the expert labels every K-th "
                        "step the learner flies (default 1: every step)")
    parser.add_argument("--capture-deg", type=float, default=None, help="the expert's LQR labels (and, "
                        "without --learner, flies) inside this attitude error, deg (default: the tracking expert "
                        "as it is)")
    parser.add_argument("--perturb-every", type=int, default=0, metavar="K",
                        help="without --learner: every K-th step (K >= 2) flies the expert's action plus noise "
                             "(label: the expert's), so that it answers from pushed states (default 0: never)")
    parser.add_argument("--perturb-std", type=float, default=0.5, help="the push's standard deviation, of g_max "
                        "(> 0; default 0.5)")
    parser.add_argument("--perturb-phase", choices=PERTURB_PHASES, default="all",
                        help="with --perturb-every: push from the start, or only once the expert's LQR holds")
    parser.add_argument("--label-band", type=float, nargs=2, default=None, metavar=("LO", "HI"),
                        help="with --learner: label only inside [LO, HI) deg of attitude error, each label the "
                             "expert's minimum-time answer from the learner's state (a capture network's DAgger)")
    parser.add_argument("--label-warm-start", choices=WARM_STARTS, default="expert",
                        help="with --label-band: each label's solve warm started from the expert's last plan "
                             "(default) or from the learner's own flight from that state (labels that correct "
                             "the learner's route)")
    parser.add_argument("--time-limit", type=float, default=300.0, help="episode time limit, s (> 0)")
    parser.add_argument("--env-kwargs", nargs="*", default=None, metavar="KEY:VALUE",
                        help=f"keywords of {ENV_ID} over the defaults {DEFAULT_ENV_KWARGS}")
    parser.add_argument("--allow-held-out", action="store_true",
                        help=f"allow the comparison's held-out starts (seeds {HELD_OUT[0]} to "
                             f"{HELD_OUT[0] + HELD_OUT[1] - 1})")
    args = parser.parse_args(argv)
    if not 1 <= args.workers <= (os.cpu_count() or 1):
        parser.error(f"--workers must be between 1 and {os.cpu_count()}, got {args.workers}")
    try:
        env_kwargs = {**DEFAULT_ENV_KWARGS, **parse_env_kwargs(args.env_kwargs)}
        options = CollectOptions(episodes=args.episodes, seed=args.seed, env_kwargs=env_kwargs,
                                 time_limit_s=args.time_limit, learner=args.learner, beta=args.beta,
                                 label_every=args.label_every, capture_deg=args.capture_deg,
                                 perturb_every=args.perturb_every, perturb_std=args.perturb_std,
                                 perturb_phase=args.perturb_phase,
                                 label_band_deg=None if args.label_band is None else tuple(args.label_band),
                                 label_warm_start=args.label_warm_start)
    except (ConfigError, ValueError) as e:
        parser.error(str(e))
    if options.overlaps_held_out() and not args.allow_held_out:
        parser.error(f"--seed {args.seed} --episodes {args.episodes} overlaps the comparison's held-out starts "
                     f"(seeds {HELD_OUT[0]} to {HELD_OUT[0] + HELD_OUT[1] - 1}); pick seeds outside them "
                     "or pass --allow-held-out")
    from tqdm import tqdm

    with tqdm(total=options.episodes, desc="episodes", file=sys.stderr) as bar:
        bar.update(sum(1 for i in range(options.episodes) if _shard(args.out, i).exists()))
        summary = collect(options, args.out, workers=args.workers, progress=bar.update)
    print(report(summary), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
