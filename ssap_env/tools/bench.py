"""Speed benchmark: ``python -m ssap_env.tools.bench [--out DIR] [--load]``.

Prints, and with ``--out`` writes as ``bench.md`` and ``bench.json``:

* this machine's FP64 peak as numba's own code reaches it (a multiply-add microbenchmark
  that vectorizes like the kernel: separate multiply and add, no FMA, the vector width
  LLVM picks), on one core and on every core at once: a virtual machine's cores may share
  a physical core's FP units, and the second figure says how much a second core can add;
* ``Pendulum-v1`` and ``gym.make("UnderactuatedPointing-v0")`` steps/s at a 0.1 s control
  period and at the default period, measured in the same run;
* the native vector env at 1, 64, 1024 and 4096 copies, on one core (``threads=1``) and
  on every core (``threads="auto"``), and the bare compiled step (no Python wrapper);

each vector figure with ns per RK4 substep, GFLOP/s (from the flop counts below) and the
percentage of the measured peak of the cores it used (one core's, or every core's at once).
``--load`` keeps one core busy with another process during the vector figures (the
"threads under load" check). ``--scaling-rounds K`` prints instead the two-core speed-up
round by round, beside the peak kernel's in the same rounds: the ceiling this machine sets
right then for code that keeps the FP units busy. ``--load-rounds K`` checks ``threads="auto"``
under load: with another process keeping one core busy, K rounds of the default against
``threads=1`` (4096 envs at 0.1 s unless ``--sizes`` says otherwise; each setting warmed up
20 steps, then the best of 3 x 100 steps), first alternating in one process, then each
setting in a fresh process; each round prints the ratio and the chooser's decision.

Flop counts, by hand from :func:`ssap_env.dynamics.rk4_substep` (a negation or abs counts
as one, comparisons as none): per stage the wheel servo 25, the derivative 58, the RK4
sum 18, the effort quadrature 11, the stage state 18 (stages 2-4); with the step's
constants and the finish (renormalization included) 539 per substep in momentum mode,
439 in torque mode (no servo). The observation and reward (:func:`ssap_env.transition._evaluate`)
take about 240 plus three atan2.
Each figure is the best of ``--repeats`` timed runs after a warm-up that compiles the kernels.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numba
import numpy as np
from numba import prange

import ssap_env
from ssap_env.env import DEFAULT_CONTROL_PERIOD
from ssap_env.jit import kernel
from ssap_env.threads import format_switches

ENV_ID = "UnderactuatedPointing-v0"
FLOPS_PER_SUBSTEP = {"momentum": 539, "torque": 439}
FLOPS_OBSERVE = 240
PEAK_LANES = 64  # independent multiply-add chains: enough to hide the latency at any vector width
#: dependent multiply-adds per element between its load and its store. With one, the store
#: port caps the loop at half the FP units' rate (Zen 3 stores one 256-bit vector per cycle:
#: 22 against 39 GFLOP/s measured on one core); with eight, the chains' latency caps it (25)
PEAK_DEPTH = 4
PEAK_FLOPS = 2 * PEAK_DEPTH * PEAK_LANES  # per iteration of one row


@kernel
def _peak_kernel(x: Any, n_iter: int) -> None:
    a, b = 0.999999, 1e-9
    for _ in range(n_iter):
        for j in range(PEAK_LANES):
            x[j] = (((x[j] * a + b) * a + b) * a + b) * a + b  # PEAK_DEPTH multiply-adds


@kernel(parallel=True)
def _peak_kernel_parallel(x: Any, n_iter: int) -> None:
    for c in prange(x.shape[0]):  # one row per thread (512 bytes apart: no shared cache line)
        _peak_kernel(x[c], n_iter)


def _time_peak(threads: int, n_iter: int) -> float:
    """Seconds for ``threads`` rows of ``n_iter`` iterations, one row per core."""
    if threads == 1:
        x = np.ones(PEAK_LANES)
        t0 = time.perf_counter()
        _peak_kernel(x, n_iter)
        return time.perf_counter() - t0
    previous = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        x = np.ones((threads, PEAK_LANES))
        t0 = time.perf_counter()
        _peak_kernel_parallel(x, n_iter)
        return time.perf_counter() - t0
    finally:
        numba.set_num_threads(previous)


def fp64_peak(seconds: float = 0.5, threads: int = 1) -> float:
    """GFLOP/s of ``threads`` cores together on independent multiply-add chains, best of 3."""
    if not isinstance(threads, int) or isinstance(threads, bool) or threads < 1:
        raise ValueError(f"threads must be a positive integer, got {threads!r}")
    _time_peak(threads, 10)  # compiles, and starts the thread pool
    n = 100_000
    best = 0.0
    for _ in range(4):
        dt = _time_peak(threads, n)
        best = max(best, PEAK_FLOPS * threads * n / dt / 1e9)
        n = max(1, int(n * seconds / 3 / max(dt, 1e-6)))
    return best


def _single_env_rate(env: gym.Env[Any, Any], steps: int, repeats: int) -> float:
    shape = env.action_space.shape
    assert shape is not None
    actions = np.random.default_rng(0).uniform(-1, 1, size=(steps, *shape)).astype(np.float32)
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


def _vector_rate(num_envs: int, control_period: float, env_steps: int, repeats: int, threads: Any,
                 bare: bool) -> tuple[float, str]:
    env = ssap_env.UnderactuatedPointingVectorEnv(num_envs, control_period=control_period, threads=threads)
    env.reset(seed=0)
    steps = max(20, env_steps // num_envs)
    actions = np.random.default_rng(0).uniform(-1, 1, size=(8, num_envs, 2))
    if bare:  # the compiled step alone (the single env's kernel, without the vector env's bookkeeping)
        from ssap_env.transition import step_kernel

        step = step_kernel()
        args = (env._x, env._p, env._task, env.scenario.reward_config, env.scenario.n_substeps, env._obs,
                env._terms, env._clip)

        def one(a: Any) -> None:
            step(args[0], a, env._mode, *args[1:])
    else:
        def one(a: Any) -> None:
            env.step(a)
    for k in range(10):  # warm-up: compilation, and the thread chooser's first timings
        one(actions[k % 8])
    best = 0.0
    for _ in range(repeats):
        t0 = time.perf_counter()
        for k in range(steps):
            one(actions[k % 8])
        best = max(best, steps * num_envs / (time.perf_counter() - t0))
    mode = env._kernel.mode
    env.close()
    return best, mode


def _scaling_rounds(num_envs: int, period: float, rounds: int, steps: int = 100
                    ) -> tuple[list[float], list[float]]:
    """Two-core over one-core speed, round by round (alternating, same process): of the vector
    env, and of the FP peak kernel (what this machine's cores give together right then).

    The best-of-three figures hide how much the parallel step varies from one stretch of
    steps to the next (how libgomp's worker threads wait between steps, and on a virtual
    machine what else the host runs on the physical cores); this shows it.
    """
    cores = numba.config.NUMBA_NUM_THREADS  # type: ignore[attr-defined]
    envs = [ssap_env.UnderactuatedPointingVectorEnv(num_envs, control_period=period, threads=t) for t in (1, cores)]
    actions = np.random.default_rng(0).uniform(-1, 1, size=(8, num_envs, 2))
    for env in envs:
        env.reset(seed=0)
        for k in range(10):
            env.step(actions[k % 8])
    fp64_peak(0.01, cores)  # compiles the peak kernels
    iter_seconds = _time_peak(1, 100_000) / 100_000  # to time the peak kernel as long as the env's round
    ratios, machine = [], []
    for _ in range(rounds):
        seconds = []
        for env in envs:
            t0 = time.perf_counter()
            for k in range(steps):
                env.step(actions[k % 8])
            seconds.append(time.perf_counter() - t0)
        ratios.append(seconds[0] / seconds[1])
        n_iter = max(1, int(seconds[0] / max(iter_seconds, 1e-12)))
        machine.append(cores * _time_peak(1, n_iter) / _time_peak(cores, n_iter))
    for env in envs:
        env.close()
    return ratios, machine


#: the goal of the "threads under load" check: the default keeps this share of one thread's speed in every round
LOAD_GOAL = 0.9


def _timed_rounds(env: Any, actions: Any, steps: int = 100, repeats: int = 3) -> float:
    """Best of ``repeats`` runs of ``steps`` steps, env-steps/s."""
    best = 0.0
    for _ in range(repeats):
        t0 = time.perf_counter()
        for k in range(steps):
            env.step(actions[k % len(actions)])
        best = max(best, steps * env.num_envs / (time.perf_counter() - t0))
    return best


def _load_env(threads: Any, num_envs: int, period: float) -> tuple[Any, Any]:
    env = ssap_env.UnderactuatedPointingVectorEnv(num_envs, control_period=period, threads=threads)
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, size=(8, num_envs, 2))
    for k in range(20):  # warm-up, as a user's first steps
        env.step(actions[k % 8])
    return env, actions


def _load_child(threads: str, num_envs: int, period: float) -> None:
    """A fresh process's figure for ``--load-rounds``: one JSON line."""
    env, actions = _load_env(threads if threads == "auto" else int(threads), num_envs, period)
    rate = _timed_rounds(env, actions)
    print(json.dumps({"rate": rate, "choice": env.kernel_choice}))


def _choice_text(choice: dict[str, Any]) -> str:
    return f"{choice['mode']} ({choice['why']}; switches: {format_switches(choice)})"


def _load_rounds(rounds: int, num_envs: int, period: float, say: Any) -> dict[str, Any]:
    """The default against ``threads=1`` under a busy core, round by round, in one process then in fresh ones."""
    out: dict[str, Any] = {"num_envs": num_envs, "period": period, "goal": LOAD_GOAL, "one_process": [],
                           "fresh_processes": []}
    envs = {t: _load_env(t, num_envs, period) for t in ("auto", 1)}
    for k in range(rounds):
        rates = {t: _timed_rounds(env, actions) for t, (env, actions) in envs.items()}
        ratio = rates["auto"] / rates[1]
        choice = envs["auto"][0].kernel_choice
        out["one_process"].append({"auto": rates["auto"], "threads_1": rates[1], "ratio": ratio, "choice": choice})
        say(f"one process, round {k + 1}: auto {rates['auto']:,.0f}, threads=1 {rates[1]:,.0f} env-steps/s, "
            f"ratio {ratio:.2f}; auto ran {_choice_text(choice)}")
    for env, _ in envs.values():
        env.close()
    for k in range(rounds):
        got = {}
        for t in ("auto", "1"):
            done = subprocess.run([sys.executable, "-m", "ssap_env.tools.bench", "--load-child", t, str(num_envs),
                                   str(period)], capture_output=True, text=True, check=True)
            got[t] = json.loads(done.stdout.strip().splitlines()[-1])
        ratio = got["auto"]["rate"] / got["1"]["rate"]
        out["fresh_processes"].append({"auto": got["auto"]["rate"], "threads_1": got["1"]["rate"], "ratio": ratio,
                                       "choice": got["auto"]["choice"]})
        say(f"fresh processes, round {k + 1}: auto {got['auto']['rate']:,.0f}, threads=1 {got['1']['rate']:,.0f} "
            f"env-steps/s, ratio {ratio:.2f}; auto ran {_choice_text(got['auto']['choice'])}")
    ratios = [r["ratio"] for part in ("one_process", "fresh_processes") for r in out[part]]
    out["worst_ratio"] = min(ratios)
    say(f"worst round: {min(ratios):.2f} of one thread's speed (goal >= {LOAD_GOAL:g} in every round: "
        f"{'met' if min(ratios) >= LOAD_GOAL else 'NOT met'})")
    return out


def busy_loop(stop: Any) -> None:
    """Keep one core busy until ``stop`` (a multiprocessing Event) is set: the "threads under load" checks."""
    x = 0.0
    while not stop.is_set():
        for _ in range(100_000):
            x = x * 0.999 + 1.0


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m ssap_env.tools.bench", description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000, help="single-env steps per timed run")
    parser.add_argument("--env-steps", type=int, default=2_000_000, help="vector env-steps per timed run")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per figure (best is kept)")
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 64, 1024, 4096], help="vector env sizes")
    parser.add_argument("--load", action="store_true", help="keep one core busy during the vector figures")
    parser.add_argument("--out", type=Path, default=None, help="folder for bench.md and bench.json")
    parser.add_argument("--scaling-rounds", type=int, default=0, metavar="K",
                        help="instead of the figures: K alternating rounds of 100 steps at 1 and at all cores, "
                             "for each size, period 0.1 s, and each round's speed-up")
    parser.add_argument("--load-rounds", type=int, default=0, metavar="K",
                        help="instead of the figures: K rounds of threads='auto' against threads=1 with one core "
                             "busy, in one process and in fresh processes (4096 envs at 0.1 s, or --sizes)")
    parser.add_argument("--load-child", nargs=3, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.load_child:
        _load_child(args.load_child[0], int(args.load_child[1]), float(args.load_child[2]))
        return
    if args.load_rounds < 0:
        parser.error(f"--load-rounds must be a non-negative integer, got {args.load_rounds}")
    if args.load_rounds:
        found: list[str] = [f"ssap_env {ssap_env.__version__}, numba {numba.__version__}, "
                            f"{numba.config.NUMBA_NUM_THREADS} numba threads; another process keeps one core busy"]  # type: ignore[attr-defined]
        print(found[0], flush=True)

        def note(line: str) -> None:
            print(line, flush=True)
            found.append(line)

        halt = mp.Event()
        loader = mp.Process(target=busy_loop, args=(halt,), daemon=True)
        loader.start()
        try:
            result = _load_rounds(args.load_rounds, args.sizes[-1], 0.1, note)  # the largest size (4096 default)
        finally:
            halt.set()
            loader.join()
        if args.out is not None:
            _write(args.out, "load_rounds", argv, found, result)
        return
    if args.scaling_rounds < 0:
        parser.error(f"--scaling-rounds must be a non-negative integer, got {args.scaling_rounds}")
    cores = numba.config.NUMBA_NUM_THREADS  # type: ignore[attr-defined]
    if args.scaling_rounds:
        wait = os.environ.get("OMP_WAIT_POLICY", "(unset)")
        found, rows = [], []
        for n in args.sizes:
            ratios, machine = _scaling_rounds(n, 0.1, args.scaling_rounds)
            rows.append({"num_envs": n, "period": 0.1, "omp_wait_policy": wait, "ratios": ratios,
                         "fp_peak_ratios": machine})
            for what, values in ((f"vector env, {n} envs, period 0.1 s", ratios), ("  FP peak kernel", machine)):
                found.append(f"{what}, {cores} cores / 1 core, OMP_WAIT_POLICY {wait}, {len(values)} rounds: "
                             + " ".join(f"{r:.2f}" for r in values) + f" (median {float(np.median(values)):.2f})")
                print(found[-1], flush=True)
        if args.out is not None:
            _write(args.out, "scaling" if wait == "(unset)" else f"scaling_{wait}", argv, found,
                   {"cores": cores, "rounds": rows})
        return
    lines = [f"ssap_env {ssap_env.__version__}, numpy {np.__version__}, numba {numba.__version__}, "
             f"gymnasium {gym.__version__}, {platform.processor() or platform.machine()}, {cores} numba threads"]
    peak = fp64_peak()
    peak_all = fp64_peak(threads=cores)
    lines.append(f"FP64 peak of numba code (multiply + add, no FMA): one core {peak:.1f} GFLOP/s, "
                 f"{cores} cores at once {peak_all:.1f} GFLOP/s ({peak_all / peak:.2f}x one core)")
    summary: dict[str, Any] = {"peak_gflops_per_core": peak, "peak_gflops_all_cores": peak_all, "cores": cores,
                               "load": args.load, "single": {}, "vector": []}
    print("\n".join(lines), flush=True)

    def say(line: str) -> None:
        print(line, flush=True)
        lines.append(line)

    pendulum = _single_env_rate(gym.make("Pendulum-v1"), args.steps, args.repeats)
    summary["single"]["Pendulum-v1"] = pendulum
    say(f"{'Pendulum-v1':<52s} {pendulum:>12,.0f} steps/s")
    for period in sorted({0.1, DEFAULT_CONTROL_PERIOD}):
        rate = _single_env_rate(gym.make(ENV_ID, control_period=period), args.steps, args.repeats)
        summary["single"][f"{ENV_ID} period {period:g}"] = rate
        say(f"{ENV_ID + f' (control period {period:g} s)':<52s} {rate:>12,.0f} steps/s "
            f"({rate / pendulum:.2f}x Pendulum-v1)")
    stop = mp.Event()
    busy = mp.Process(target=busy_loop, args=(stop,), daemon=True) if args.load else None
    if busy is not None:
        busy.start()
        say("(another process keeps one core busy from here on)")
    try:
        for period in sorted({0.1, DEFAULT_CONTROL_PERIOD}):
            n_sub = round(period / 0.05)
            flops = n_sub * FLOPS_PER_SUBSTEP["momentum"] + FLOPS_OBSERVE
            for threads, label, used in ((1, "1 core", 1), ("auto", f"{cores} cores (auto)", cores)):
                for n in args.sizes:
                    for bare in ((False, True) if n == 4096 and threads == 1 else (False,)):
                        rate, mode = _vector_rate(n, period, args.env_steps, args.repeats, threads, bare)
                        gflops = rate * flops / 1e9
                        row = {"period": period, "num_envs": n, "threads": threads, "bare_kernel": bare,
                               "env_steps_per_s": rate, "ns_per_substep": 1e9 / (rate * n_sub) * used,
                               "gflops": gflops, "percent_of_peak": 100 * gflops / (peak if used == 1 else peak_all),
                               "ran": mode}
                        summary["vector"].append(row)
                        what = f"{'bare step' if bare else 'vector env'}, {n} envs, period {period:g} s, {label}"
                        say(f"{what:<52s} {rate:>12,.0f} env-steps/s  {row['ns_per_substep']:6.1f} ns/substep/core"
                            f"  {gflops:5.2f} GFLOP/s  {row['percent_of_peak']:4.1f} % of peak  [{mode}]")
    finally:
        if busy is not None:
            stop.set()
            busy.join()
    if args.out is not None:
        _write(args.out, "bench", argv, lines, summary)


def _write(out: Path, name: str, argv: list[str] | None, lines: list[str], summary: dict[str, Any]) -> None:
    """``OUT/NAME.md`` (the command and the printout) and ``OUT/NAME.json``."""
    from ssap_env.files import atomic_write_text

    out.mkdir(parents=True, exist_ok=True)
    env = "OMP_WAIT_POLICY=active " if os.environ.get("OMP_WAIT_POLICY") == "active" else ""
    cmd = " ".join([f"{env}python -m ssap_env.tools.bench", *(sys.argv[1:] if argv is None else argv)])
    atomic_write_text(out / f"{name}.md", f"`{cmd}`\n\n```\n" + "\n".join(lines) + "\n```\n")
    atomic_write_text(out / f"{name}.json", json.dumps(summary, indent=2) + "\n")
    print(f"wrote {out / (name + '.md')} and {name}.json")


if __name__ == "__main__":
    main()
