"""Monte Carlo maps on Ray: ``python -m baselines.sweep SPEC.yml --out DIR``.

Runs the design of a spec (:mod:`baselines.sweep.spec`: grid or random over the fields of
``SpacecraftParams``, the target geometry and ``ControllerParams``; N starts per point from
the paper's distribution) on the compiled closed loop of :mod:`baselines.montecarlo.closed_loop`, one
Ray task per chunk of runs, one numba thread per task.

* Ray: by default an in-process local cluster (``ray.init``) of ``--workers`` CPUs
  (default: all) whose processes listen on and talk over 127.0.0.1 only
  (:func:`start_local_ray`); ``--address HOST:PORT`` joins a cluster started with
  ``ray start --head`` (see docs/scale-out.md for the multi-node recipe).
* Output ``DIR``: ``spec.json`` (the spec and its fingerprint), ``chunks/*.parquet`` (one
  file per finished task, written atomically), ``results.parquet`` (every run: point,
  run, all parameters, t_f, converged, final errors, max wheel momentum, torque-limited
  time), ``summary.md`` / ``summary.json`` (statistics per point), ``timing.json`` and
  ``sweep_<name>_<x>_<y>.png`` heat maps of the spec's ``plots``.
* Results depend on (seed, point, run) only: bit-identical to the direct engine
  (:func:`baselines.sweep.engine.run_direct`) for any ``--workers`` and ``chunk_runs``.
* Faults: a killed worker's task is retried by Ray (``max_retries``); ``--resume``
  keeps the finished chunk files of an interrupted sweep and runs the rest.
* Bad input (unknown names, out-of-range values, an empty design, an unreachable
  ``--address``) fails before anything is written.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from baselines.sweep import reaper
from baselines.sweep.engine import chunk_path, chunk_plan, chunk_table, read_chunk, run_chunk, sort_table, write_table
from baselines.sweep.report import heat_maps, point_statistics, write_summary
from baselines.sweep.spec import SpecError, SweepSpec, load_spec
from ssap_env.files import atomic_write

__all__ = ["main", "run_sweep", "start_local_ray", "connect", "disconnect", "loopback_environment", "SweepError",
           "print_timing"]

#: retries of a task whose worker process died (Ray's own retry of system failures)
MAX_RETRIES = 5
#: projection of the wall time of a map of this many runs
PROJECTED_RUNS = 10**7
PROJECTED_WORKERS = (1, 2, 8, 32, 128, 512)


class SweepError(RuntimeError):
    """A sweep that cannot start (output folder, cluster address); nothing was written."""


def loopback_environment() -> None:
    """Keep a local Ray cluster on 127.0.0.1: its node address, and so every listener and peer.

    Ray resolves a node address of 127.0.0.1 to the machine's interface address
    (``services.resolve_ip_for_localhost``) unless clusters are disabled, which on Linux is
    ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``; with the node address 127.0.0.1 its gRPC
    servers bind 127.0.0.1 instead of 0.0.0.0. Set before ``ray`` is imported (read at
    import) and inherited by the raylet and the workers; patched in if ray is already
    imported. Usage statistics (a report to Ray's server) are switched off as well.
    """
    os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"
    os.environ["RAY_USAGE_STATS_ENABLED"] = "0"  # no usage report to Ray's server: this cluster talks to itself only
    if "ray" in sys.modules:
        from ray._private import ray_constants

        ray_constants.ENABLE_RAY_CLUSTER = False


def _worker_env() -> dict[str, Any]:
    return {"env_vars": {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}}


#: the pipe to the running reaper of the local cluster this process started (baselines.sweep.reaper)
_reaper: subprocess.Popen[bytes] | None = None


def _close_reaper() -> None:
    """End of file to the reaper: it kills what is left of the cluster (nothing after a clean shutdown)."""
    global _reaper
    if _reaper is not None:
        assert _reaper.stdin is not None
        _reaper.stdin.close()
        _reaper.wait()
        _reaper = None


def start_local_ray(num_cpus: int | None = None) -> None:
    """An in-process local Ray cluster on the loopback address (no dashboard) that leaves no process behind.

    A reaper (:mod:`baselines.sweep.reaper`), started before the cluster, kills what is left of it when this
    process ends in any way (SIGKILL included) or calls :func:`disconnect`.
    """
    global _reaper
    loopback_environment()
    import ray

    _close_reaper()
    # its own session: a Ctrl-C in the terminal reaches the driver only, and the reaper stays to clean up after it
    _reaper = subprocess.Popen([sys.executable, reaper.__file__, str(os.getpid()), os.path.dirname(ray.__file__)],
                               stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                               start_new_session=True)
    try:
        # address="local": always a new cluster (a bare ray.init() would join one `ray start` left on this machine)
        ray.init(address="local", num_cpus=num_cpus, include_dashboard=False, _node_ip_address="127.0.0.1",
                 log_to_driver=False, configure_logging=False, runtime_env=_worker_env())
    except BaseException:
        _close_reaper()  # what a failed start left running goes with it
        raise


def disconnect() -> None:
    """Shut Ray down in this process; a local cluster it started is gone, processes included, on return."""
    import ray

    ray.shutdown()
    _close_reaper()


def _check_reachable(address: str) -> None:
    if address == "auto":
        return
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit():
        raise SweepError(f"--address must be HOST:PORT of a Ray head (ray start --head prints it) or 'auto', "
                         f"got {address!r}")
    try:
        socket.create_connection((host, int(port)), timeout=5).close()
    except OSError as e:
        raise SweepError(f"cannot reach a Ray cluster at --address {address}: {e}; start one with "
                         f"`ray start --head --port={port}` or drop --address for an in-process cluster") from e


def connect(address: str | None, workers: int | None) -> bool:
    """Use the running Ray, join ``address`` or start a local cluster; True if we started it."""
    if workers is not None and workers < 1:
        raise SweepError(f"--workers must be >= 1, got {workers}")
    if address is not None:
        _check_reachable(address)
    if "ray" in sys.modules:
        import ray

        if ray.is_initialized():
            return False
    if address is None:
        try:
            start_local_ray(workers)
        except Exception as e:  # Ray raises many kinds here (ports, shared memory, a stale session...)
            first = str(e).strip().splitlines()[0] if str(e).strip() else ""
            raise SweepError(f"cannot start a local Ray cluster ({type(e).__name__}: {first}); join a running one "
                             "with --address HOST:PORT (ray start --head), or give fewer --workers") from e
        return True
    if address.split(":")[0] in ("127.0.0.1", "localhost"):
        loopback_environment()  # otherwise Ray would reach its own head through the interface address
    import ray

    try:
        ray.init(address=address, log_to_driver=False, configure_logging=False, runtime_env=_worker_env())
    except (ConnectionError, RuntimeError, ValueError) as e:
        raise SweepError(f"cannot join the Ray cluster at --address {address}: {e}") from e
    return True


def _chunk_task(settings: tuple[int, float, bool], point: Any, start: int, stop: int) -> dict[str, Any]:
    """The Ray task: one chunk on one numba thread (the task owns one CPU)."""
    import numba

    numba.set_num_threads(1)
    return run_chunk(settings, point, start, stop)


def _check_out(spec: SweepSpec, out: Path, resume: bool) -> None:
    """Refuse an --out that holds something else (before any cluster starts or file is written)."""
    meta = out / "spec.json"
    if meta.exists():
        saved = json.loads(meta.read_text())
        if not resume:
            raise SweepError(f"{out} already holds a sweep ({saved.get('name')}): pass --resume to continue it "
                             "or choose another --out")
        if saved.get("fingerprint") != spec.fingerprint():
            raise SweepError(f"--resume: {out} holds a different sweep ({saved.get('name')}: other points, runs, "
                             "seed or t_max); choose another --out")
    elif out.exists() and any(out.iterdir()):
        raise SweepError(f"--out {out} exists and is not a sweep folder (no spec.json): choose another --out")


def _write_spec(spec: SweepSpec, out: Path) -> None:
    meta = out / "spec.json"
    text = json.dumps({"name": spec.name, "fingerprint": spec.fingerprint(), "spec": spec.source}, indent=1,
                      default=str) + "\n"
    atomic_write(meta, lambda tmp: Path(tmp).write_text(text))


def run_sweep(spec: SweepSpec, out: Path, *, address: str | None = None, workers: int | None = None,
              resume: bool = False, progress: bool = True) -> dict[str, Any]:
    """Run (or finish, with ``resume``) a sweep into ``out``; returns the timing record."""
    from tqdm import tqdm

    _check_out(spec, out, resume)
    started = connect(address, workers)
    import ray

    try:
        _write_spec(spec, out)
        fp = spec.fingerprint()
        plan = chunk_plan(spec)
        todo = []
        for task in plan:
            p, c, start, stop = task
            path = chunk_path(out, p, c)
            if not (resume and path.exists() and read_chunk(path, fp, stop - start) is not None):
                todo.append(task)
        total = sum(stop - start for *_, start, stop in plan)
        done_runs = total - sum(stop - start for *_, start, stop in todo)
        cpus = int(ray.cluster_resources().get("CPU", 1))
        window = 2 * (workers or cpus)  # tasks in flight: keeps every CPU busy without flooding the queue
        remote = ray.remote(num_cpus=1, max_retries=MAX_RETRIES)(_chunk_task)
        settings = spec.settings()
        t0 = time.perf_counter()
        busy = 0.0
        warm = [0.0, 0]  # busy time and runs of the chunks that were not a worker's first
        first = [0.0, 0, 0]  # busy time, runs and count of the workers' first chunks
        pending: dict[Any, tuple[int, int, int, int]] = {}
        queue = iter(todo)
        bar = tqdm(total=total, initial=done_runs, unit="run", disable=not progress, desc=spec.name, smoothing=0.05)
        try:
            while True:
                for task in queue:
                    p, _, start, stop = task
                    pending[remote.remote(settings, spec.points[p], start, stop)] = task
                    if len(pending) >= window:
                        break
                if not pending:
                    break
                ready, _ = ray.wait(list(pending), num_returns=1)
                for ref in ready:
                    p, c, start, stop = pending.pop(ref)
                    result = ray.get(ref)
                    busy += result["busy_s"]
                    if result.get("first_in_process"):
                        first[0] += result["busy_s"]
                        first[1] += stop - start
                        first[2] += 1
                    else:
                        warm[0] += result["busy_s"]
                        warm[1] += stop - start
                    write_table(chunk_path(out, p, c), chunk_table(spec, spec.points[p], start, stop, result), fp)
                    bar.update(stop - start)
        finally:
            bar.close()
            for ref in pending:
                ray.cancel(ref, force=True)
        wall = time.perf_counter() - t0
    finally:
        if started:
            disconnect()
    ran = total - done_runs
    timing = _timing(spec, ran, wall, busy, len(todo), workers or cpus, warm, first)
    _finish(spec, out)
    atomic_write(out / "timing.json", lambda tmp: Path(tmp).write_text(json.dumps(timing, indent=1) + "\n"))
    return timing


def _timing(spec: SweepSpec, ran: int, wall: float, busy: float, tasks: int, workers: int,
            warm: list[float] | None = None, first: list[float] | None = None) -> dict[str, Any]:
    """Throughput and the projected wall time of PROJECTED_RUNS runs from the measured per-run and per-task cost.

    A worker's first chunk includes the engine's one-time warm-up (numba loading or compiling its kernels):
    the per-run cost is taken from the other chunks (``warm``: busy s, runs), and the warm-up, what the first
    chunks (``first``: busy s, runs, count) took beyond that, is reported per worker and counted once per
    worker in the projection. When every chunk was a worker's first, the per-run cost includes the warm-up
    (``per_run_includes_warmup``).
    """
    t: dict[str, Any] = {"runs": ran, "tasks": tasks, "workers": workers, "wall_s": round(wall, 3),
                         "busy_s": round(busy, 3), "runs_per_s": round(ran / wall, 2) if wall > 0 and ran else None}
    if ran and tasks:
        warm_busy, warm_runs = (warm or [0.0, 0])[:2]
        first_busy, first_runs, first_count = (first or [0.0, 0, 0])[:3]
        includes = not warm_runs
        per_run = busy / ran if includes else warm_busy / warm_runs
        warmup = 0.0 if includes or not first_count else max(0.0, first_busy - first_runs * per_run) / first_count
        # whatever a worker spent outside the engine: scheduling, transfer, start-up, idle tail
        per_task = max(0.0, workers * wall - busy) / tasks
        n_tasks = math.ceil(PROJECTED_RUNS / spec.chunk_runs)
        t["busy_s_per_run"] = per_run
        t["per_run_includes_warmup"] = includes
        t["warmup_s_per_worker"] = round(warmup, 3)
        t["overhead_s_per_task"] = per_task
        t["projected_wall_s"] = {str(w): round((PROJECTED_RUNS * per_run + n_tasks * per_task) / w + warmup, 1)
                                 for w in PROJECTED_WORKERS}
    return t


def _finish(spec: SweepSpec, out: Path) -> None:
    """results.parquet (sorted, one row group per point), the summary and the heat maps, from the chunk files."""
    fp = spec.fingerprint()
    by_point: dict[int, list[tuple[int, int, int]]] = {}
    for p, c, start, stop in chunk_plan(spec):
        by_point.setdefault(p, []).append((c, start, stop))
    rows = []
    tmp = out / ".results.parquet.tmp"
    writer = None
    try:
        for point in spec.points:
            cols = None
            if point.feasible:
                parts = []
                for c, start, stop in by_point[point.index]:
                    table = read_chunk(chunk_path(out, point.index, c), fp, stop - start)
                    if table is None:
                        raise SweepError(f"chunk {chunk_path(out, point.index, c)} is missing or unreadable")
                    parts.append(table)
                table = sort_table(pa.concat_tables(parts))
                if writer is None:
                    writer = pq.ParquetWriter(tmp, table.schema.with_metadata({"ssap_sweep": fp}),
                                              compression="zstd")
                writer.write_table(table, row_group_size=max(1, table.num_rows))
                cols = {k: table.column(k).to_numpy() for k in ("t_f", "max_wheel_momentum", "torque_limited_time",
                                                                 "final_attitude_error")}
            rows.append(point_statistics(point, cols))
        if writer is not None:
            writer.close()
            writer = None
            os.replace(tmp, out / "results.parquet")
    finally:
        if writer is not None:
            writer.close()
        tmp.unlink(missing_ok=True)
    write_summary(spec, rows, out)
    pairs = spec.plots or ([(spec.varied[0], spec.varied[1])] if len(spec.varied) == 2 else [])
    for x, y in pairs:
        heat_maps(spec, rows, out, x, y)


def print_timing(t: dict[str, Any]) -> None:
    print(f"{t['runs']} runs in {t['tasks']} tasks on {t['workers']} workers: {t['wall_s']:.1f} s wall, "
          f"{t['runs_per_s'] or 0:.0f} runs/s")
    if "projected_wall_s" in t:
        if t.get("per_run_includes_warmup"):
            print(f"measured: {1e3 * t['busy_s_per_run']:.2f} ms engine time per run, including each worker's "
                  f"one-time warm-up (every chunk was a worker's first: a larger map measures the warm cost), "
                  f"{1e3 * t['overhead_s_per_task']:.1f} ms other time per task")
        else:
            print(f"measured: {1e3 * t['busy_s_per_run']:.2f} ms engine time per run (warm), "
                  f"{t['warmup_s_per_worker']:.1f} s one-time warm-up per worker (numba loading or compiling), "
                  f"{1e3 * t['overhead_s_per_task']:.1f} ms other time per task")
        print(f"projected wall time of {PROJECTED_RUNS:.0e} runs (linear scaling, these CPUs): "
              + ", ".join(f"{w} workers {float(s) / 3600:.2f} h" for w, s in t["projected_wall_s"].items()))


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m baselines.sweep", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("spec", type=Path, help="sweep spec (YAML), e.g. baselines/sweeps/h0_gmax.yml")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--address", default=None, help="join this Ray cluster (HOST:PORT of `ray start --head`, or auto)")
    p.add_argument("--workers", type=int, default=None, help="CPUs of the local cluster / tasks in flight")
    p.add_argument("--resume", action="store_true", help="keep the finished chunks in --out and run the rest")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """The command; bad input raises SpecError / SweepError (the CLI prints them and exits with 2)."""
    args = parse_args(argv)
    spec = load_spec(args.spec)
    timing = run_sweep(spec, args.out, address=args.address, workers=args.workers, resume=args.resume,
                       progress=not args.quiet)
    infeasible = sum(not p.feasible for p in spec.points)
    print(f"{spec.name}: {len(spec.points)} points ({infeasible} infeasible) x {spec.runs} runs -> {args.out}")
    print_timing(timing)
    return timing


if __name__ == "__main__":
    try:
        main()
    except (SpecError, SweepError) as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
