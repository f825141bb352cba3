"""A fixed-rate flight loop around an exported policy: ``python -m training.flight DIR [DIR ...] --episodes N``.

Reads only ``DIR/policy.onnx`` and ``DIR/interface.json`` (written by :mod:`training.export`; the
file's sha256 is checked against the interface), makes the env the interface names, and flies
``N`` episodes from ``env.reset(seed=SEED + i)``: at every control period one ONNX Runtime call on
the float32 observation (batch 1, one intra-op and one inter-op thread: one core), whose action
goes to ``env.step`` as float32. Residual agents add the analytic law outside the network, as
``interface.json`` says (:class:`OnnxController`). Every call is timed with
``time.perf_counter_ns``: the ONNX call alone and the whole controller (observation in, action
out, the analytic part included). The report (``OUT/report.md``, ``OUT/summary.json``) gives
p50 / p99 / max latency in µs, success and t_f per episode, and whether the controller fits the
budget: its worst call within ``--budget-us`` (default 1000 µs), which must itself fit in the
control period (2 Hz at the default 0.5 s). ``--realtime X`` paces the loop at X times real time
(1: the control period on the wall clock) and counts missed deadlines; by default the loop runs
as fast as it can, one call per simulated period, which changes neither the actions nor t_f.
``--runtime numpy`` evaluates the same ``policy.onnx`` with NumPy instead of ONNX Runtime
(:class:`training.numpy_policy.NumpyPolicy`, BLAS on one thread): no session, a few µs less per call;
``--runtime numba`` runs an MLP actor's graph as one compiled call (:class:`training.numba_policy.NumbaPolicy`).
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import time
from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from training.export import INPUT, OUTPUT, SCHEMA, UsageError, make_env, require, session
from training.imitation.bc import capture_angle_rad
from training.imitation.gated import gate_angle_rad
from training.loading import WRAPPER_KEYWORDS

__all__ = ["OnnxController", "SB3Controller", "run_episodes", "record_observations", "fly", "main"]

#: controller calls on the first observation before the first episode, not counted (as flight software does at
#: boot: the first ONNX Runtime calls allocate, and the analytic law of a residual agent compiles on its first call)
WARMUP_CALLS = 20
DEFAULT_BUDGET_US = 1000.0
#: what evaluates policy.onnx: ONNX Runtime (one thread), NumPy (training.numpy_policy) or one compiled call of an
#: MLP actor's graph (training.numba_policy)
RUNTIMES = ("onnx", "numpy", "numba")
Act = Callable[[NDArray[np.float32], NDArray[np.bool_]], NDArray[np.float32]]


def load_interface(folder: Path) -> dict[str, Any]:
    """``folder/interface.json``, checked against ``folder/policy.onnx`` (present, same sha256, known schema)."""
    from training.export import _sha256

    if not folder.is_dir():
        raise UsageError(f"DIR: {str(folder)!r} is not a folder (expected one written by python -m training.export "
                         "AGENT --out DIR, holding policy.onnx and interface.json)")
    missing = [n for n in ("policy.onnx", "interface.json") if not (folder / n).is_file()]
    if missing:
        raise UsageError(f"DIR: {str(folder)!r} has no {' or '.join(missing)} (expected both, as written by "
                         "python -m training.export AGENT --out DIR)")
    try:
        interface: dict[str, Any] = json.loads((folder / "interface.json").read_text())
    except json.JSONDecodeError as e:
        raise UsageError(f"DIR: {folder / 'interface.json'} is not JSON ({e})") from e
    if interface.get("schema") != SCHEMA:
        raise UsageError(f"DIR: {folder / 'interface.json'} has schema {interface.get('schema')!r}, "
                         f"expected {SCHEMA!r}")
    gate = interface.get("gate")
    inner = None if gate is None else gate.get("inner")
    for section in [interface["network"], *([gate["network"]] if gate is not None else []),
                    *([inner["network"]] if inner is not None else [])]:
        path = folder / section["file"]
        if not path.is_file():
            raise UsageError(f"DIR: {str(folder)!r} has no {section['file']} (interface.json names it)")
        sha = _sha256(path)
        if sha != section["sha256"]:
            raise UsageError(f"DIR: {path} has sha256 {sha}, but interface.json says {section['sha256']}: the "
                             "files do not belong together")
    return interface


class OnnxController:
    """Observation -> env action from an exported folder, timing each call (``onnx_ns``: the network,
    ``step_ns``: the whole controller).

    ``act(obs, starts)`` takes float32 observations ``(n, n_obs)`` and which rows start an
    episode; for a residual agent it adds the analytic action with the gate and latch of
    ``interface.json`` exactly as :meth:`training.loading.Agent.predict` does. ``runtime``
    (:data:`RUNTIMES`) says what evaluates ``policy.onnx``.
    """

    def __init__(self, folder: Path, runtime: str = "onnx") -> None:
        if runtime not in RUNTIMES:
            raise UsageError(f"--runtime must be one of {list(RUNTIMES)}, got {runtime!r}")
        self.interface = load_interface(folder)
        self.runtime = runtime
        self._network = self._load(folder / "policy.onnx", runtime)
        gate = self.interface.get("gate")
        self._capture = None if gate is None else self._load(folder / gate["network"]["file"], runtime)
        self._gate_rad = math.nan if gate is None else float(gate["capture_rad"])
        inner = None if gate is None else gate.get("inner")
        self._hold = None if inner is None else self._load(folder / inner["network"]["file"], runtime)
        self._inner_rad = -math.inf if inner is None else float(inner["capture_rad"])
        self.onnx_ns: list[int] = []
        self.step_ns: list[int] = []
        r = self.interface["residual"]
        self.analytic: Any = None
        if r is not None:
            from baselines.policies.analytic import AnalyticPolicy
            from ssap_env.env import UnderactuatedPointingEnv

            self.analytic = AnalyticPolicy(UnderactuatedPointingEnv(**self.interface["env_kwargs"]))
            self.scale, self.gate = float(r["residual_scale"]), float(r["gate_deg"])
        self._state: Any = None
        self._latched: NDArray[np.bool_] = np.zeros(0, dtype=bool)

    def warm_up(self, obs: NDArray[np.float32], calls: int = 20) -> None:
        """``calls`` untimed controller calls (ONNX Runtime's first allocations, the analytic law's compiled
        kernels), then a fresh episode state."""
        for _ in range(calls):
            self.act(obs, np.ones(len(obs), dtype=bool))
        self.onnx_ns.clear()
        self.step_ns.clear()
        self._state, self._latched = None, np.zeros(0, dtype=bool)

    @staticmethod
    def _load(path: Path, runtime: str) -> Callable[[NDArray[np.float32]], NDArray[np.float32]]:
        if runtime == "numpy":
            from training.numpy_policy import NumpyPolicy

            return NumpyPolicy(path)
        if runtime == "numba":
            from training.numba_policy import NumbaPolicy

            return NumbaPolicy(path)
        onnx_session = session(path)
        return lambda obs: onnx_session.run([OUTPUT], {INPUT: obs})[0]

    def network(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        """The network call alone (ONNX Runtime, NumPy or compiled), timed; for a gated pair the gate and the
        network it picks (both, on their rows, when a batch straddles the gate)."""
        t0 = time.perf_counter_ns()
        out: NDArray[np.float32]
        if self._capture is None:
            out = self._network(obs)
        elif len(obs) == 1:
            theta = gate_angle_rad(obs[0])
            net = self._network if theta >= self._gate_rad else self._capture
            out = (self._hold if self._hold is not None and theta < self._inner_rad else net)(obs)
        else:
            theta_all = capture_angle_rad(obs)
            held = theta_all < self._inner_rad
            inside = (theta_all < self._gate_rad) & ~held
            out = np.empty((len(obs), 2), dtype=np.float32)
            for mask, network in ((held, self._hold), (inside, self._capture), (~(held | inside), self._network)):
                if mask.any():
                    assert network is not None
                    out[mask] = network(np.ascontiguousarray(obs[mask]))
        self.onnx_ns.append(time.perf_counter_ns() - t0)
        return out

    def act(self, obs: NDArray[np.float32], starts: NDArray[np.bool_]) -> NDArray[np.float32]:
        t0 = time.perf_counter_ns()
        action = self.network(obs)
        if self.analytic is not None:
            from training.residual import residual_action, update_latch

            if self._latched.shape != starts.shape:
                self._latched = np.zeros(starts.shape, dtype=bool)
            self._latched = self._latched & ~starts
            analytic, self._state = self.analytic.predict(obs, self._state, starts)
            self._latched = update_latch(self._latched, obs, self.gate)
            action = residual_action(analytic, action, self.scale, obs, self.gate, self._latched)
        self.step_ns.append(time.perf_counter_ns() - t0)
        return action


class SB3Controller:
    """The same ``act`` through the SB3 agent (:class:`training.loading.Agent`), for comparisons."""

    def __init__(self, agent: Any) -> None:
        self.agent = agent
        self._state: Any = None

    def act(self, obs: NDArray[np.float32], starts: NDArray[np.bool_]) -> NDArray[np.float32]:
        action, self._state = self.agent.predict(obs, self._state, starts, deterministic=True)
        return np.asarray(action, dtype=np.float32)


def run_episodes(act: Act, env_id: str, env_kwargs: dict[str, Any], seeds: list[int], parallel: int = 1,
                 on_obs: Callable[[NDArray[np.float32]], bool] | None = None, realtime: float = 0.0
                 ) -> dict[str, Any]:
    """One episode per seed (``env.reset(seed=s)``), ``parallel`` envs in lockstep, one ``act`` call per step.

    Returns ``t_f`` (s, NaN without success) and ``steps`` per seed, in the order of ``seeds``, and
    with ``realtime`` > 0 the number of calls that ended after their deadline (``missed``). ``on_obs``
    sees every batch of observations before it is acted on and stops the run by returning True.
    A finished env restarts with the next seed, so a batch row always holds one running episode.
    """
    envs = [make_env(env_id, env_kwargs) for _ in range(min(parallel, len(seeds)))]
    n = len(envs)
    period = float(envs[0].unwrapped.scenario.control_period)
    t_f = np.full(len(seeds), math.nan)
    steps = np.zeros(len(seeds), dtype=np.int64)
    episode = np.full(n, -1)  # index into seeds of the episode each row flies
    obs = np.zeros((n, envs[0].observation_space.shape[0]), dtype=np.float32)
    starts = np.ones(n, dtype=bool)
    active = np.ones(n, dtype=bool)
    following = 0
    for k in range(n):
        obs[k] = envs[k].reset(seed=seeds[following])[0]
        episode[k], following = following, following + 1
    missed, deadline = 0, time.perf_counter_ns()
    while active.any():
        if on_obs is not None and on_obs(obs[active]):
            break
        actions = act(obs, starts)
        if realtime > 0:  # the controller's output is due at the end of this period
            deadline += int(period / realtime * 1e9)
            now = time.perf_counter_ns()
            if now > deadline:
                missed += 1
            else:
                time.sleep((deadline - now) / 1e9)
        starts[:] = False
        for k in np.flatnonzero(active).tolist():
            o, _, terminated, truncated, info = envs[k].step(actions[k])
            obs[k] = o
            i = int(episode[k])
            steps[i] += 1
            if terminated or truncated:
                if info.get("is_success"):
                    t_f[i] = info["time"]
                if following < len(seeds):
                    obs[k] = envs[k].reset(seed=seeds[following])[0]
                    episode[k], following = following, following + 1
                    starts[k] = True
                else:
                    active[k] = False
    for env in envs:
        env.close()
    return {"t_f": t_f, "steps": steps, "missed": missed}


def record_observations(agent: Any, n: int, seed: int = 0, parallel: int = 20) -> NDArray[np.float32]:
    """``n`` observations the SB3 agent meets flying episodes from seeds ``seed, seed + 1, ...``."""
    seen: list[NDArray[np.float32]] = []
    count = 0

    def keep(obs: NDArray[np.float32]) -> bool:
        nonlocal count
        seen.append(obs.copy())
        count += len(obs)
        return count >= n

    env_kwargs = {k: v for k, v in agent.env_kwargs.items() if k not in WRAPPER_KEYWORDS}
    # every episode gives at least one observation, so n seeds are enough
    run_episodes(SB3Controller(agent).act, agent.env_id, env_kwargs, list(range(seed, seed + n)), parallel,
                 on_obs=keep)
    return np.concatenate(seen)[:n]


def one_thread(runtime: str) -> AbstractContextManager[None]:
    """The NumPy runtime's BLAS on one thread (the ONNX session has one of its own)."""
    if runtime == "numpy":
        from training.numpy_policy import one_blas_thread

        return one_blas_thread()
    return nullcontext()


def _percentiles_us(ns: list[int]) -> dict[str, float]:
    a = np.asarray(ns, dtype=np.float64) / 1e3
    return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)), "max": float(a.max())}


def fly(folder: Path, episodes: int, seed: int, budget_us: float, realtime: float = 0.0,
        runtime: str = "onnx") -> dict[str, Any]:
    """Fly ``episodes`` episodes of the exported policy in ``folder``, one env, one call per period."""
    controller = OnnxController(folder, runtime)
    i = controller.interface
    env = make_env(i["env_id"], i["env_kwargs"])
    first = env.reset(seed=seed)[0][None]
    env.close()
    with one_thread(runtime):
        controller.warm_up(first, WARMUP_CALLS)
        t0 = time.perf_counter()
        result = run_episodes(controller.act, i["env_id"], i["env_kwargs"], list(range(seed, seed + episodes)),
                              realtime=realtime)
        wall = time.perf_counter() - t0
    t_f = result["t_f"]
    ok = t_f[np.isfinite(t_f)]
    onnx_us, step_us = _percentiles_us(controller.onnx_ns), _percentiles_us(controller.step_ns)
    period_us = 1e6 * i["control_period_s"]
    return {
        "agent": i["agent"], "dir": str(folder), "env_id": i["env_id"], "env_kwargs": i["env_kwargs"],
        "residual": i["residual"] is not None, "episodes": episodes, "seed": seed, "runtime": runtime,
        "control_period_s": i["control_period_s"], "calls": len(controller.step_ns), "warmup_calls": WARMUP_CALLS,
        "onnx_us": onnx_us, "controller_us": step_us, "budget_us": budget_us,
        "fits": bool(step_us["max"] <= budget_us <= period_us),
        "successes": int(len(ok)), "success_rate": len(ok) / episodes,
        "t_f_p50": float(np.median(ok)) if len(ok) else math.nan,
        "t_f_p90": float(np.percentile(ok, 90)) if len(ok) else math.nan,
        "t_f": [None if not math.isfinite(v) else float(v) for v in t_f], "steps": result["steps"].tolist(),
        "realtime": realtime, "missed_deadlines": result["missed"] if realtime > 0 else None,
        "wall_time_s": round(wall, 2), "sha256": i["network"]["sha256"],
    }


def _machine() -> dict[str, Any]:
    import os

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    ort = require("onnxruntime")
    return {"cpu": cpu, "cores": os.cpu_count(), "load_average_1min": round(os.getloadavg()[0], 2),
            "onnxruntime": ort.__version__, "numpy": np.__version__, "python": platform.python_version(),
            "threads": {"intra_op": 1, "inter_op": 1}}


def report(summary: dict[str, Any]) -> str:
    """report.md of a run of this command."""
    from baselines.reporting import markdown_table

    rows = []
    for r in summary["runs"]:
        o, c = r["onnx_us"], r["controller_us"]
        rows.append([r["agent"], r.get("runtime", "onnx"), f"{r['control_period_s']:g}",
                     f"{r['successes']} / {r['episodes']}",
                     "-" if math.isnan(r["t_f_p50"]) else f"{r['t_f_p50']:.1f}", f"{r['calls']:,}",
                     f"{o['p50']:.1f} / {o['p99']:.1f} / {o['max']:.1f}",
                     f"{c['p50']:.1f} / {c['p99']:.1f} / {c['max']:.1f}" + (" (with the analytic law)"
                                                                           if r["residual"] else ""),
                     "yes" if r["fits"] else "**no**"])
    m = summary["machine"]
    budget = summary["budget_us"]
    text = [f"# Flight loop: {len(summary['runs'])} exported policies", "",
            f"Command: `{summary['command']}`", "",
            f"One env per policy, episodes from `env.reset(seed={summary['seed']} + i)`, i < {summary['episodes']}; "
            f"one call of `policy.onnx` per control period on the float32 observation (batch 1; runtime onnx: ONNX "
            f"Runtime, {m['threads']['intra_op']} intra-op / {m['threads']['inter_op']} inter-op thread; numpy: "
            f"training.numpy_policy, BLAS on one thread; numba: training.numba_policy, one compiled call), after "
            f"{WARMUP_CALLS} warm-up calls. Latency from `time.perf_counter_ns` around the network call and around the "
            f"whole controller (observation in, action out). Fits: the controller's worst call within the budget of "
            f"{budget:g} µs, and the budget within the control period. {m['cpu']}, {m['cores']} cores (shared with "
            f"other work: load average {m['load_average_1min']:g} at the end), onnxruntime {m['onnxruntime']}, "
            f"Python {m['python']}.", "",
            markdown_table(["policy", "runtime", "period (s)", "success", "t_f p50 (s)", "calls",
                            "network call p50 / p99 / max (µs)", "controller p50 / p99 / max (µs)",
                            f"fits {budget:g} µs"], rows), ""]
    return "\n".join(text)


def run(argv: list[str] | None = None) -> int:
    """The command without the error handling of :func:`main`."""
    parser = argparse.ArgumentParser(prog="python -m training.flight", description=__doc__.splitlines()[0])
    parser.add_argument("dirs", nargs="+", type=Path, metavar="DIR",
                        help="folders written by python -m training.export (policy.onnx + interface.json)")
    parser.add_argument("--episodes", type=int, default=10, help="episodes per policy (default 10)")
    parser.add_argument("--seed", type=int, default=12345, help="seed of the first start (default 12345)")
    parser.add_argument("--budget-us", type=float, default=DEFAULT_BUDGET_US,
                        help="compute budget per control period, µs (default 1000: 1 ms per step)")
    parser.add_argument("--realtime", type=float, default=0.0, metavar="X",
                        help="pace the loop at X times real time (1: the control period on the wall clock; "
                             "default 0: as fast as possible)")
    parser.add_argument("--runtime", default="onnx", choices=RUNTIMES,
                        help="what evaluates policy.onnx: onnx (ONNX Runtime, default), numpy (NumPy ufuncs, "
                             "training.numpy_policy) or numba (an MLP actor's graph as one compiled call, "
                             "training.numba_policy)")
    parser.add_argument("--out", type=Path, default=Path("results/flight"), help="report folder")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        raise UsageError(f"--episodes must be an integer >= 1, got {args.episodes}")
    if not (math.isfinite(args.budget_us) and args.budget_us > 0):
        raise UsageError(f"--budget-us must be a finite time in µs > 0, got {args.budget_us}")
    if not (math.isfinite(args.realtime) and args.realtime >= 0):
        raise UsageError(f"--realtime must be a finite factor >= 0 (0: unpaced), got {args.realtime}")
    for d in args.dirs:
        load_interface(d)  # every folder checked before the first flight
    runs = [fly(d, args.episodes, args.seed, args.budget_us, args.realtime, args.runtime) for d in args.dirs]
    shown = " ".join(str(d) for d in args.dirs)
    command = (f"python -m training.flight {shown} --episodes {args.episodes} --seed {args.seed}"
               + (f" --budget-us {args.budget_us:g}" if args.budget_us != DEFAULT_BUDGET_US else "")
               + (f" --realtime {args.realtime:g}" if args.realtime else "")
               + (f" --runtime {args.runtime}" if args.runtime != "onnx" else "") + f" --out {args.out}")
    summary = {"command": command, "episodes": args.episodes, "seed": args.seed, "budget_us": args.budget_us,
               "machine": _machine(), "runs": runs}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    text = report(summary)
    (args.out / "report.md").write_text(text)
    print(text)
    return 0


def main(argv: list[str] | None = None) -> int:
    try:
        return run(argv)
    except (UsageError, ImportError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
