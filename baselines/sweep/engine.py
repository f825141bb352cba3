"""The work of a sweep: seeded starts, one chunk of runs on the compiled engine, chunk files.

Starts: run r of point p is row r % SEED_BLOCK of ``paper_states`` drawn from
``SeedSequence(seed, spawn_key=(0, p, r // SEED_BLOCK))`` (``p`` = 0 for every point with
``common_starts``). ``paper_states`` draws row by row, so a chunk that covers part of a
block regenerates the block's prefix and takes its rows: the starts of a run depend on
(seed, point, run) only, never on ``chunk_runs`` or the number of workers. Each run's
arithmetic in :func:`baselines.montecarlo.closed_loop.run_closed_loop` is independent of the other
rows and of the thread count, so the results are bit-identical to one direct call.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from numpy.typing import NDArray

from baselines.montecarlo.campaigns import run_states
from baselines.sweep.spec import PARAMETERS, SEED_BLOCK, Point, SweepSpec
from ssap_env.files import atomic_write
from ssap_env.geometry import Geometry, rest_attitudes, sensor_axis
from ssap_env.initial_states import paper_states

__all__ = ["METRICS", "point_geometry", "point_starts", "run_chunk", "run_direct", "chunk_table", "chunk_path",
           "write_table", "read_chunk", "chunk_plan"]

FloatArray = NDArray[np.float64]
#: per-run result columns (SI units, rad): t_f is NaN where the run did not converge by t_max
METRICS = ("t_f", "initial_attitude_error", "final_attitude_error", "final_rate", "max_wheel_momentum",
           "torque_limited_time")


def point_geometry(point: Point) -> Geometry:
    """The paper's pointing problem at this point (H along N3, tau in the N1-N3 plane), as campaigns.paper_problem."""
    a = point.target_elevation
    return rest_attitudes(sensor_axis(point.sensor_elevation, point.sensor_azimuth),
                          [0.0, 0.0, point.spacecraft.residual_momentum], [math.cos(a), 0.0, math.sin(a)])


def point_starts(seed: int, common_starts: bool, point: Point, start: int, stop: int) -> FloatArray:
    """Initial states of runs [start, stop) of a point (see the module docstring)."""
    sc = point.spacecraft
    key = 0 if common_starts else point.index
    parts = []
    for block in range(start // SEED_BLOCK, (stop - 1) // SEED_BLOCK + 1):
        lo, hi = max(start, block * SEED_BLOCK), min(stop, (block + 1) * SEED_BLOCK)
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(0, key, block)))
        rows = paper_states(rng, hi - block * SEED_BLOCK, sc.inertia, sc.residual_momentum)
        parts.append(rows[lo - block * SEED_BLOCK:])
    return np.concatenate(parts)


#: whether this process has run a chunk: its first pays the engine's warm-up (numba loading or compiling)
_warm = False


def run_chunk(settings: tuple[int, float, bool], point: Point, start: int, stop: int) -> dict[str, Any]:
    """Runs [start, stop) of a point on the compiled engine: METRICS arrays, the busy time, and whether it
    was this process's first chunk (``first_in_process``: its busy time includes the engine's warm-up).

    ``settings`` = (seed, t_max, common_starts) of the spec (:meth:`SweepSpec.settings`), so a
    task carries one point, not the whole design.
    """
    global _warm
    first, _warm = not _warm, True
    t0 = time.perf_counter()
    seed, t_max, common = settings
    x0 = point_starts(seed, common, point, start, stop)
    r = run_states(x0, point.spacecraft, point_geometry(point), point.controller, t_max=t_max)
    out: dict[str, Any] = {m: getattr(r, m) for m in METRICS}
    out["busy_s"] = time.perf_counter() - t0
    out["first_in_process"] = first
    return out


def run_direct(spec: SweepSpec) -> pa.Table:
    """The whole sweep in this process, one engine call per point (the reference for the Ray path)."""
    tables = [chunk_table(spec, p, 0, spec.runs, run_chunk(spec.settings(), p, 0, spec.runs))
              for p in spec.points if p.feasible]
    return sort_table(pa.concat_tables(tables)) if tables else empty_table(spec)


def chunk_plan(spec: SweepSpec) -> list[tuple[int, int, int, int]]:
    """Tasks (point, chunk, start, stop) of the feasible points."""
    plan = []
    for p in spec.points:
        if p.feasible:
            for c, start in enumerate(range(0, spec.runs, spec.chunk_runs)):
                plan.append((p.index, c, start, min(spec.runs, start + spec.chunk_runs)))
    return plan


def _column(name: str, value: Any, n: int) -> pa.Array:
    if isinstance(value, bool):
        return pa.array(np.full(n, value))
    if isinstance(value, str):
        return pa.array([value] * n, pa.string())
    return pa.array(np.full(n, float(value)))


def schema_names() -> list[str]:
    return ["point", "run", *PARAMETERS, *METRICS, "converged"]


def chunk_table(spec: SweepSpec, point: Point, start: int, stop: int, result: dict[str, Any]) -> pa.Table:
    """Columnar rows of one chunk: point, run, every parameter of the point, the metrics, converged."""
    n = stop - start
    cols: dict[str, pa.Array] = {"point": pa.array(np.full(n, point.index, dtype=np.int32)),
                                 "run": pa.array(np.arange(start, stop, dtype=np.int64))}
    for name in PARAMETERS:
        cols[name] = _column(name, point.values[name], n)
    for m in METRICS:
        cols[m] = pa.array(np.asarray(result[m], dtype=np.float64))
    cols["converged"] = pa.array(np.isfinite(result["t_f"]))
    return pa.table(cols)


def empty_table(spec: SweepSpec) -> pa.Table:
    p = spec.points[0]
    return chunk_table(spec, p, 0, 0, {m: np.empty(0) for m in METRICS})


def sort_table(table: pa.Table) -> pa.Table:
    return table.sort_by([("point", "ascending"), ("run", "ascending")])


def chunk_path(out: Path, point: int, chunk: int) -> Path:
    return out / "chunks" / f"p{point:06d}_c{chunk:06d}.parquet"


def write_table(path: Path, table: pa.Table, fingerprint: str) -> None:
    """Parquet written under a temporary name in the same folder and renamed: never half a file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    table = table.replace_schema_metadata({"ssap_sweep": fingerprint})
    # fixed row groups: the file layout does not depend on how the rows were computed
    atomic_write(path, lambda tmp: pq.write_table(table, tmp, row_group_size=65536, compression="zstd"))


def read_chunk(path: Path, fingerprint: str, rows: int) -> pa.Table | None:
    """A finished chunk of this sweep, or None if the file is unreadable; a different sweep's raises."""
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowInvalid):
        return None
    meta = table.schema.metadata or {}
    if meta.get(b"ssap_sweep", b"").decode() != fingerprint:
        raise ValueError(f"{path} belongs to a different sweep (other spec, seed or runs): use another --out")
    return table.replace_schema_metadata(None) if table.num_rows == rows else None
