"""First runs on a new machine: ``python -m training.cold_start [--out DIR] [--only NAME ...]``.

Each scenario runs in a fresh Python process twice: first with an empty numba cache
(``NUMBA_CACHE_DIR`` set to a new temporary folder: what a new user and every CI run
pay, compiling included), then again with the cache that run filled (every later run).
Printed, and with ``--out`` written as ``cold_start.md`` and ``cold_start.json``: the
wall time of each phase against its goal, and for the cold run the compiled functions
that took longest (numba's compile events; *exclusive* time, without the functions
compiled inside them, and how many specializations).

Scenarios (``--only`` picks some):

* ``single``: ``gym.make("UnderactuatedPointing-v0")``, ``reset``, 100 ``step`` calls;
* ``vector``: ``gym.make_vec(..., num_envs=4096, vectorization_mode="vector_entry_point")``,
  ``reset`` and the first step, then 10 more (the thread chooser's parallel kernel);
* ``montecarlo``: an 8-run Table 1 campaign with each build of the engine (``libm``, ``simd``);
* ``main``: the README's main job, ``python -m training.compare --episodes 100``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["SCENARIOS", "GOALS_S", "main", "table"]

#: the goals of the issue "A first result in a minute", s: (scenario, phase) -> (cold, warm)
GOALS_S: dict[tuple[str, str], tuple[float | None, float | None]] = {
    ("single", "total"): (10.0, None),
    ("vector", "to first step"): (15.0, None),
    ("main", "total"): (90.0, 20.0),
}


def _single() -> dict[str, float]:
    t0 = time.perf_counter()
    import gymnasium as gym
    import numpy as np

    import ssap_env  # noqa: F401

    t1 = time.perf_counter()
    env = gym.make("UnderactuatedPointing-v0")
    env.reset(seed=0)
    t2 = time.perf_counter()
    for a in np.random.default_rng(0).uniform(-1, 1, size=(100, 2)).astype(np.float32):
        env.step(a)
    t3 = time.perf_counter()
    return {"import": t1 - t0, "make and reset": t2 - t1, "100 steps": t3 - t2, "total": t3 - t0}


def _vector() -> dict[str, float]:
    t0 = time.perf_counter()
    import gymnasium as gym
    import numpy as np

    import ssap_env  # noqa: F401

    t1 = time.perf_counter()
    env = gym.make_vec("UnderactuatedPointing-v0", num_envs=4096, vectorization_mode="vector_entry_point")
    env.reset(seed=0)
    t2 = time.perf_counter()
    actions = np.zeros((4096, 2))
    env.step(actions)
    t3 = time.perf_counter()
    for _ in range(10):
        env.step(actions)
    t4 = time.perf_counter()
    return {"import": t1 - t0, "make and reset": t2 - t1, "first step": t3 - t2, "to first step": t3 - t0,
            "10 more steps": t4 - t3}


def _montecarlo() -> dict[str, float]:
    t0 = time.perf_counter()
    from baselines.montecarlo.campaigns import CASES, run_campaign

    t1 = time.perf_counter()
    out = {"import": t1 - t0}
    for lib in ("libm", "simd"):
        t = time.perf_counter()
        run_campaign(CASES["nominal"], 8, math_lib=lib)
        out[f"8 runs, {lib}"] = time.perf_counter() - t
    return out


def _main_job() -> dict[str, float]:
    t0 = time.perf_counter()
    from training import compare

    with tempfile.TemporaryDirectory() as out:
        with open(os.devnull, "w") as sink:
            stdout, sys.stdout = sys.stdout, sink
            try:
                code = compare.main(["--episodes", "100", "--quiet", "--out", out])
            finally:
                sys.stdout = stdout
    if code != 0:
        raise SystemExit(f"training.compare exited with {code}")
    return {"total": time.perf_counter() - t0}


#: scenario name -> (what it does, the function that runs it in the child process)
SCENARIOS: dict[str, tuple[str, Callable[[], dict[str, float]]]] = {
    "single": ('gym.make("UnderactuatedPointing-v0"), reset, 100 steps', _single),
    "vector": ("gym.make_vec(..., num_envs=4096), reset, first step; 10 more steps", _vector),
    "montecarlo": ("an 8-run Table 1 campaign, libm build then simd build", _montecarlo),
    "main": ("python -m training.compare --episodes 100 (the README's main job)", _main_job),
}


def _child(name: str) -> None:
    """Run one scenario here, with numba's compile events recorded, and print its JSON result."""
    from numba.core import event

    compiled: dict[str, list[float]] = {}
    stack: list[list[float]] = []

    class Listener(event.Listener):
        def on_start(self, ev: Any) -> None:
            stack.append([time.perf_counter(), 0.0])

        def on_end(self, ev: Any) -> None:
            start, inner = stack.pop()
            spent = time.perf_counter() - start
            if stack:
                stack[-1][1] += spent
            fn = getattr(ev.data["dispatcher"], "py_func", None)
            key = f"{fn.__module__}.{fn.__qualname__}" if fn is not None else str(ev.data["dispatcher"])
            row = compiled.setdefault(key, [0.0, 0.0])
            row[0] += spent - inner
            row[1] += 1

    event.register("numba:compile", Listener())  # type: ignore[no-untyped-call]
    phases = SCENARIOS[name][1]()
    top = sorted(compiled.items(), key=lambda kv: -kv[1][0])
    print(json.dumps({"phases": phases, "compile_s": sum(v[0] for v in compiled.values()),
                      "compiled": [{"function": k, "exclusive_s": v[0], "count": int(v[1])} for k, v in top]}))


def _run(name: str, cache: str) -> dict[str, Any]:
    env = {**os.environ, "NUMBA_CACHE_DIR": cache}
    done = subprocess.run([sys.executable, "-m", "training.cold_start", "--child", name], env=env,
                          capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise SystemExit(f"scenario {name!r} failed:\n{done.stderr[-4000:]}")
    result: dict[str, Any] = json.loads(done.stdout.strip().splitlines()[-1])
    return result


def _goal(name: str, phase: str, which: int, seconds: float) -> str:
    goal = GOALS_S.get((name, phase), (None, None))[which]
    if goal is None:
        return ""
    return f"<= {goal:g} s: {'met' if seconds <= goal else 'NOT met'}"


TABLE_HEADER = ("| scenario | phase | cold (s) | warm (s) | goal |", "|---|---|---|---|---|")


def scenario_rows(name: str, result: dict[str, Any]) -> list[str]:
    """Markdown table rows of one scenario's summary entry (``{"cold": ..., "warm": ...}``)."""
    rows = []
    for phase, seconds in result["cold"]["phases"].items():
        w = result["warm"]["phases"][phase]
        goals = "; ".join(g for g in (_goal(name, phase, 0, seconds), _goal(name, phase, 1, w)) if g)
        rows.append(f"| {name} | {phase} | {seconds:.1f} | {w:.1f} | {goals} |")
    return rows


def table(summary: dict[str, Any]) -> str:
    """The phase table of a whole summary (``cold_start.json``)."""
    return "\n".join([*TABLE_HEADER, *(r for name, res in summary["scenarios"].items()
                                        for r in scenario_rows(name, res))])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m training.cold_start", description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="+", choices=list(SCENARIOS), default=list(SCENARIOS), metavar="NAME",
                        help=f"scenarios to run (default all: {', '.join(SCENARIOS)})")
    parser.add_argument("--top", type=int, default=8, help="slowest compiled functions listed per scenario")
    parser.add_argument("--out", type=Path, default=None, help="folder for cold_start.md and cold_start.json")
    parser.add_argument("--child", choices=list(SCENARIOS), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        _child(args.child)
        return 0
    if args.top < 0:
        parser.error(f"--top must be a non-negative integer, got {args.top}")
    import numba

    lines = [f"numba {numba.__version__}, Python {sys.version.split()[0]}, {os.cpu_count()} CPUs; each scenario in "
             "a new process, cold (empty NUMBA_CACHE_DIR) then warm (the cache the cold run filled)"]
    print(lines[0], flush=True)
    summary: dict[str, Any] = {"scenarios": {}}
    rows = list(TABLE_HEADER)
    kernels: list[str] = []
    for name in args.only:
        with tempfile.TemporaryDirectory(prefix="numba-cold-") as cache:
            cold = _run(name, cache)
            warm = _run(name, cache)
        summary["scenarios"][name] = {"does": SCENARIOS[name][0], "cold": cold, "warm": warm}
        mine = scenario_rows(name, summary["scenarios"][name])
        rows += mine
        print("\n".join(mine), flush=True)
        kernels.append(f"{name} ({SCENARIOS[name][0]}): {cold['compile_s']:.1f} s compiling in the cold run, "
                       f"{len(cold['compiled'])} functions; slowest:")
        kernels += [f"    {k['exclusive_s']:6.2f} s  x{k['count']}  {k['function']}"
                    for k in cold["compiled"][:args.top]]
    text = "\n".join(lines + ["", *rows, "", "Compile time per function (cold runs; exclusive):", "", "```",
                              *kernels, "```"])
    print("\n".join(["", *kernels]))
    if args.out is not None:
        from ssap_env.files import atomic_write_text

        args.out.mkdir(parents=True, exist_ok=True)
        cmd = " ".join(["python -m training.cold_start", *(sys.argv[1:] if argv is None else argv)])
        atomic_write_text(args.out / "cold_start.md", f"`{cmd}`\n\n{text}\n")
        atomic_write_text(args.out / "cold_start.json", json.dumps(summary, indent=2) + "\n")
        print(f"wrote {args.out / 'cold_start.md'} and cold_start.json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
