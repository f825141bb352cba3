"""Ray's overhead against the direct engine: ``python -m baselines.sweep.bench SPEC.yml --workers 2``.

Runs the same spec twice on this machine: the direct engine in this process (one
``run_closed_loop`` call per point on ``--workers`` numba threads, after a warm-up call)
and :func:`baselines.sweep.run_sweep` on a local Ray cluster of ``--workers`` CPUs (one
numba thread per task; its workers' start-up and JIT-cache loads are counted). Checks that
the two give bit-identical results and prints runs/s, the overhead and the projected wall
time of a 10^7-run map per worker count.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numba
import pyarrow.parquet as pq

from baselines.sweep.engine import run_chunk, run_direct
from baselines.sweep.run import PROJECTED_RUNS, print_timing, run_sweep
from baselines.sweep.spec import load_spec


def main(argv: list[str] | None = None) -> dict[str, float]:
    p = argparse.ArgumentParser(prog="python -m baselines.sweep.bench", description=__doc__.split("\n\n")[0])
    p.add_argument("spec", type=Path)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", type=Path, default=None, help="sweep folder (default: a temporary one)")
    args = p.parse_args(argv)
    spec = load_spec(args.spec)
    runs = spec.runs * sum(pt.feasible for pt in spec.points)

    numba.set_num_threads(args.workers)
    run_chunk(spec.settings(), spec.points[0], 0, 2)  # JIT cache loaded before the clock starts
    t0 = time.perf_counter()
    direct = run_direct(spec)
    t_direct = time.perf_counter() - t0
    print(f"direct engine, {args.workers} threads: {runs} runs in {t_direct:.1f} s, {runs / t_direct:.0f} runs/s")

    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp) / "sweep"
        t0 = time.perf_counter()
        timing = run_sweep(spec, out, workers=args.workers, progress=False)
        t_ray = time.perf_counter() - t0
        table = pq.read_table(out / "results.parquet")
        for c in direct.column_names:
            a, b = direct.column(c).to_numpy(), table.column(c).to_numpy()
            same = a.tolist() == b.tolist() if a.dtype == object else a.tobytes() == b.tobytes()
            if not same:
                raise AssertionError(f"Ray and direct results differ in column {c}")
    print(f"Ray, {args.workers} workers: {runs} runs in {t_ray:.1f} s with cluster start/stop and summary "
          f"({runs / t_ray:.0f} runs/s), {timing['wall_s']:.1f} s for the tasks ({runs / timing['wall_s']:.0f} runs/s)")
    print_timing(timing)
    result = {"runs": runs, "workers": args.workers, "direct_s": t_direct, "ray_total_s": t_ray,
              "ray_tasks_s": timing["wall_s"], "overhead_total": t_ray / t_direct - 1,
              "overhead_tasks": timing["wall_s"] / t_direct - 1,
              "engine_share_of_worker_time": timing["busy_s"] / (args.workers * timing["wall_s"])}
    print(f"bit-identical: yes; Ray overhead vs direct: {100 * result['overhead_tasks']:+.1f} % (tasks), "
          f"{100 * result['overhead_total']:+.1f} % (with cluster start/stop and summary); engine busy "
          f"{100 * result['engine_share_of_worker_time']:.1f} % of the workers' time")
    print(f"projected {PROJECTED_RUNS:.0e} runs, direct engine at this rate: "
          f"{PROJECTED_RUNS / (runs / t_direct) / 3600:.2f} h on {args.workers} threads")
    print(json.dumps({k: round(v, 4) if isinstance(v, float) else v for k, v in result.items()}))
    return result


if __name__ == "__main__":
    main()
