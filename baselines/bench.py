"""Monte Carlo speed benchmark: ``python -m baselines.bench``.

Times the continuous-time closed loop on the paper's campaigns: the nominal 10,000-run
campaign and all five Table 1 campaigns (50,000 runs), with the compiled kernels already
warm (a 16-run warm-up compiles them first). Uses every core numba sees
(``NUMBA_NUM_THREADS`` to change it).
"""

from __future__ import annotations

import argparse
import time

import numba

from baselines.campaigns import CASES, run_campaign


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m baselines.bench", description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=10_000, help="runs per campaign (default 10000)")
    parser.add_argument("--nominal-only", action="store_true", help="time only the nominal campaign")
    args = parser.parse_args(argv)
    run_campaign(CASES["nominal"], 16, seed=99)  # compile
    print(f"numba threads: {numba.get_num_threads()}")
    total, runs = 0.0, 0
    for case in CASES.values():
        t0 = time.perf_counter()
        r = run_campaign(case, args.runs, seed=0, chunk_runs=args.runs)
        dt = time.perf_counter() - t0
        total += dt
        runs += args.runs
        print(f"{case.label:<12s} {args.runs} runs in {dt:6.1f} s  ({args.runs / dt:6.0f} runs/s), "
              f"converged {100 * (r['t_f'] == r['t_f']).mean():.2f} %")
        if args.nominal_only:
            return
    print(f"{'all':<12s} {runs} runs in {total:6.1f} s  ({runs / total:6.0f} runs/s)")


if __name__ == "__main__":
    main()
