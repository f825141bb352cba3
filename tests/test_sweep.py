"""Monte Carlo maps on a real 2-worker local Ray cluster: bit-identity, killed workers, resume, bad input, loopback."""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

pytest.importorskip("ray")

from baselines.montecarlo.campaigns import paper_problem, run_states  # noqa: E402
from baselines.montecarlo.law import ControllerParams  # noqa: E402
from baselines.sweep.engine import METRICS, chunk_path, point_starts, run_direct  # noqa: E402
from baselines.sweep.run import SweepError, main, run_sweep  # noqa: E402
from baselines.sweep.spec import SpecError, parse_spec  # noqa: E402
from ssap_env.params import SpacecraftParams  # noqa: E402

SMALL = {"name": "small", "runs": 20, "seed": 3, "chunk_runs": 7,
         "parameters": {"residual_momentum": [0.6, 0.85, 1.1], "g_max": [0.04, 0.06]}}




def _columns(path: Path) -> dict[str, np.ndarray]:
    t = pq.read_table(path)
    return {c: t.column(c).to_numpy() for c in t.column_names}


def _assert_bitwise(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> None:
    assert sorted(a) == sorted(b)
    for k in a:
        same = a[k].tolist() == b[k].tolist() if a[k].dtype == object else a[k].tobytes() == b[k].tobytes()
        assert a[k].dtype == b[k].dtype and same, k


def test_starts_do_not_depend_on_chunking():
    spec = parse_spec({**SMALL, "runs": 2500})
    p = spec.points[4]
    whole = point_starts(3, False, p, 0, 2500)
    parts = np.concatenate([point_starts(3, False, p, a, b) for a, b in ((0, 7), (7, 999), (999, 1001), (1001, 2500))])
    assert whole.tobytes() == parts.tobytes()
    assert not np.array_equal(whole[:10], point_starts(3, False, spec.points[0], 0, 10))  # per-point streams
    assert np.array_equal(point_starts(3, True, p, 0, 5)[:, :4], point_starts(3, True, spec.points[1], 0, 5)[:, :4])


def test_map_matches_single_process_engine_bit_for_bit(cluster, tmp_path):
    spec = parse_spec(SMALL)
    run_sweep(spec, tmp_path / "a", progress=False)
    ours = _columns(tmp_path / "a" / "results.parquet")
    direct = run_direct(spec)
    _assert_bitwise(ours, {c: direct.column(c).to_numpy() for c in direct.column_names})
    # the same point straight through the campaign engine (paper_problem, run_states), no sweep code but the starts
    p = spec.points[3]
    assert p.values["residual_momentum"] == 0.85 and p.values["max_torque"] == 0.06
    r = run_states(point_starts(3, False, p, 0, 20), SpacecraftParams(max_torque=0.06), paper_problem(0.85),
                   ControllerParams(), t_max=1500.0)
    for m in METRICS:
        assert ours[m][ours["point"] == 3].tobytes() == getattr(r, m).tobytes(), m
    # other chunking, one task in flight at a time: the same file, byte for byte
    run_sweep(parse_spec({**SMALL, "chunk_runs": 20}), tmp_path / "b", workers=1, progress=False)
    assert (tmp_path / "a" / "results.parquet").read_bytes() == (tmp_path / "b" / "results.parquet").read_bytes()
    assert (tmp_path / "a" / "summary.json").read_text() == (tmp_path / "b" / "summary.json").read_text()
    assert (tmp_path / "a" / "sweep_small_residual_momentum_max_torque.png").stat().st_size > 1000


def _task_pids() -> list[int]:
    pids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if (d / "cmdline").read_bytes().startswith(b"ray::_chunk_task"):
                    pids.append(int(d.name))
            except OSError:
                pass
    return pids


def test_killed_worker_is_retried_with_the_same_result(cluster, tmp_path):
    raw = {**SMALL, "runs": 40, "chunk_runs": 4, "parameters": {"residual_momentum": [0.6, 1.1]}}
    killed: list[int] = []
    stop = threading.Event()

    def killer() -> None:
        while not stop.is_set() and not killed:
            for pid in _task_pids():  # a worker process while it runs a chunk
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)
                break
            time.sleep(0.002)

    thread = threading.Thread(target=killer)
    thread.start()
    try:
        run_sweep(parse_spec(raw), tmp_path / "k", progress=False)
    finally:
        stop.set()
        thread.join()
    assert killed, "no worker was caught running a task"
    direct = run_direct(parse_spec(raw))
    _assert_bitwise(_columns(tmp_path / "k" / "results.parquet"),
                    {c: direct.column(c).to_numpy() for c in direct.column_names})


def test_resume_equals_uninterrupted(cluster, tmp_path):
    spec = parse_spec(SMALL)
    full, cut = tmp_path / "full", tmp_path / "cut"
    run_sweep(spec, full, progress=False)
    # what an interrupted sweep leaves: spec.json, some finished chunks, a temporary file of an unfinished one
    (cut / "chunks").mkdir(parents=True)
    shutil.copy(full / "spec.json", cut / "spec.json")
    kept = [chunk_path(full, p, c) for p, c in ((0, 0), (0, 2), (3, 1), (5, 2))]
    for f in kept:
        shutil.copy(f, cut / "chunks" / f.name)
    (cut / "chunks" / ".p000001_c000000.parquet.x.tmp").write_bytes(b"PAR1 half")
    with pytest.raises(SweepError, match="pass --resume"):
        run_sweep(spec, cut, progress=False)
    timing = run_sweep(spec, cut, resume=True, progress=False)
    assert timing["tasks"] == 18 - len(kept)
    assert (full / "results.parquet").read_bytes() == (cut / "results.parquet").read_bytes()
    with pytest.raises(SweepError, match="different sweep"):
        run_sweep(parse_spec({**SMALL, "seed": 4}), cut, resume=True, progress=False)


@pytest.mark.parametrize("change, match", [
    ({"parameters": {"residual_momentun": [1.0]}}, r"unknown parameter 'residual_momentun'; did you mean "
                                                   r"'residual_momentum'\?"),
    ({"parameters": {"kapa": [0.1]}}, r"did you mean 'kappa'"),
    ({"parameters": {"max_torque": [0.05, -1.0]}}, r"grid point 1 \(max_torque=-1.0\): max_torque must be finite "
                                                   r"and in \(0, inf\)"),
    ({"parameters": {"H0": [0.85, 2.5]}}, r"grid point 1 \(residual_momentum=2.5\): residual_momentum must be "
                                          r"below max_wheel_momentum"),
    ({"parameters": {"kappa": [0.5, 1.5]}}, r"grid point 1 \(kappa=1.5\): kappa must be in \(0, 1\)"),
    ({"parameters": {"J1": [10, 30]}}, r"grid point 1 \(J1=30\): inertia .* is not a rigid body"),
    ({"parameters": {"H0": []}}, r"empty list of values: the grid has no points"),
    ({"parameters": {}}, r"the design is empty"),
    ({"runs": 0}, r"runs must be an integer >= 1"),
    ({"chunk_run": 5}, r"unknown key 'chunk_run'; did you mean 'chunk_runs'"),
    ({"parameters": {"H0": {"linspace": [0.5, 1.0]}}}, r"three numbers"),
])
def test_bad_specs_name_the_problem(tmp_path, change, match):
    spec = tmp_path / "bad.yml"
    import yaml

    spec.write_text(yaml.safe_dump({**SMALL, **change}))
    with pytest.raises(SpecError, match=match):
        main([str(spec), "--out", str(tmp_path / "out"), "--quiet"])
    assert not (tmp_path / "out").exists()


def test_unreachable_address_writes_nothing(tmp_path):
    import socket

    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    spec = tmp_path / "s.yml"
    import yaml

    spec.write_text(yaml.safe_dump(SMALL))
    with pytest.raises(SweepError, match=rf"cannot reach a Ray cluster at --address 127.0.0.1:{port}"):
        main([str(spec), "--out", str(tmp_path / "out"), "--address", f"127.0.0.1:{port}", "--quiet"])
    assert not (tmp_path / "out").exists()


def test_infeasible_points_are_kept_without_runs(cluster, tmp_path):
    raw = {"name": "la", "runs": 4, "parameters": {"sensor_elevation_deg": [20, 60], "target_elevation_deg": [25, 40]}}
    spec = parse_spec(raw)
    assert [p.feasible for p in spec.points] == [True, True, True, False]  # 60 + 40 > 90 (Eq. 11)
    run_sweep(spec, tmp_path / "la", progress=False)
    cols = _columns(tmp_path / "la" / "results.parquet")
    assert sorted(set(cols["point"].tolist())) == [0, 1, 2]
    assert (tmp_path / "la" / "sweep_la_sensor_elevation_deg_target_elevation_deg.png").exists()


def _descendants(root: int) -> set[int]:
    children: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(d.name))
    out, todo = {root}, [root]
    while todo:
        for c in children.get(todo.pop(), []):
            if c not in out:
                out.add(c)
                todo.append(c)
    return out


LOOPBACK = re.compile(r"^(127\.\d+\.\d+\.\d+|\[::ffff:127\.\d+\.\d+\.\d+\]|\[::1\]|\*|0\.0\.0\.0|\[::\]):(\d+|\*)$")


def test_local_cluster_listens_and_talks_on_loopback_only(cluster):
    cluster.get([cluster.remote(lambda: 1).remote()])  # workers up
    pids = _descendants(os.getpid())
    sockets = []
    for proto in ("-t", "-u"):
        out = subprocess.run(["ss", "-anpH", proto], capture_output=True, text=True, check=True).stdout
        for line in out.splitlines():
            m = re.search(r"pid=(\d+)", line)
            if m and int(m.group(1)) in pids:
                f = line.split()
                sockets.append((f[0], f[3], f[4]))  # state, local, peer
    assert len(sockets) > 5, sockets  # gcs, raylet, workers, driver
    for state, local, peer in sockets:
        assert re.match(r"^(127\.\d+\.\d+\.\d+|\[::ffff:127\.\d+\.\d+\.\d+\]|\[::1\]):\d+$", local), (state, local)
        if state not in ("LISTEN", "UNCONN"):
            assert LOOPBACK.match(peer) and not peer.startswith(("*", "0.0.0.0", "[::]")), (state, peer)


@pytest.mark.slow
def test_ctrl_c_then_resume_equals_uninterrupted(tmp_path):
    """The command interrupted (SIGINT) after a few chunks, then --resume: the same results file."""
    import sys

    import yaml

    # 240 chunks, ~20 s of work: on a quiet machine a smaller map could finish before the signal lands
    raw = {**SMALL, "runs": 200, "chunk_runs": 5}
    n_chunks = len(parse_spec(raw).points) * 200 // 5
    spec_file = tmp_path / "s.yml"
    spec_file.write_text(yaml.safe_dump(raw, sort_keys=False))  # point order = spec order
    out = tmp_path / "cut"
    cmd = [sys.executable, "-m", "baselines.sweep", str(spec_file), "--out", str(out), "--workers", "2", "--quiet"]
    # A test run started in the background by a non-interactive shell inherits SIGINT as ignored (POSIX),
    # and so would the command: give it the default disposition, as a terminal's Ctrl-C would find it.
    proc = subprocess.Popen(cmd, cwd=Path(__file__).resolve().parent.parent, start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 120
        while len(list((out / "chunks").glob("*.parquet"))) < 3 and time.monotonic() < deadline:
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)  # only the group this test started
    done = len(list((out / "chunks").glob("*.parquet")))
    assert proc.returncode != 0 and 3 <= done < n_chunks and not (out / "results.parquet").exists()
    resumed = subprocess.run([*cmd, "--resume"], cwd=Path(__file__).resolve().parent.parent,
                             capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    direct = run_direct(parse_spec(raw))
    _assert_bitwise(_columns(out / "results.parquet"), {c: direct.column(c).to_numpy() for c in direct.column_names})


def test_timing_reports_the_warm_cost_and_the_warm_up_apart():
    """A worker's first chunk pays numba's warm-up: the per-run cost comes from the other chunks, the warm-up is
    reported per worker, and the projection counts it once per worker, not once per run."""
    from types import SimpleNamespace

    from baselines.sweep.run import PROJECTED_RUNS, _timing

    spec = SimpleNamespace(chunk_runs=100)
    # 2 workers: first chunks of 100 runs took 5.1 s each (5 s warm-up + 100 x 1 ms), 8 more chunks 0.1 s each
    t = _timing(spec, 1000, 6.0, 2 * 5.1 + 8 * 0.1, 10, 2, warm=[0.8, 800], first=[10.2, 200, 2])
    assert t["busy_s_per_run"] == pytest.approx(1e-3) and not t["per_run_includes_warmup"]
    assert t["warmup_s_per_worker"] == pytest.approx(5.0)
    # 1e7 runs x 1 ms + 1e5 tasks x 0.1 s other time + one 5 s warm-up: 5.6 h on one worker, not the 31 h that
    # the mean over every chunk (11 ms per run) would project
    assert t["projected_wall_s"]["1"] == pytest.approx(PROJECTED_RUNS * 1e-3 + (PROJECTED_RUNS / 100) * 0.1 + 5.0)
    mixed = _timing(spec, 200, 5.2, 10.2, 2, 2, warm=[0.0, 0], first=[10.2, 200, 2])
    assert mixed["per_run_includes_warmup"] and mixed["busy_s_per_run"] == pytest.approx(0.051)


def test_a_ray_start_failure_is_one_error_line_and_exit_2(tmp_path, monkeypatch, capsys):
    import runpy

    from baselines.sweep import run

    def broken(num_cpus=None):
        raise RuntimeError("Failed to start the GCS server\nlong Ray log ...")

    monkeypatch.setattr(run, "start_local_ray", broken)
    if "ray" in sys.modules:  # an earlier test's cluster would be used instead of starting one
        import ray

        ray.shutdown()
    spec = tmp_path / "s.yml"
    spec.write_text((Path(__file__).resolve().parent.parent / "baselines" / "sweeps" / "h0_gmax.yml").read_text())
    monkeypatch.setattr(sys, "argv", ["baselines.sweep", str(spec), "--out", str(tmp_path / "out"), "--quiet"])
    with pytest.raises(SystemExit) as done:
        runpy.run_module("baselines.sweep", run_name="__main__")
    assert done.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: cannot start a local Ray cluster (RuntimeError: Failed to")
    assert "--address" in err[0]


_DRIVER = """
import time
from baselines.sweep.run import start_local_ray
start_local_ray(1)
print("ready", flush=True)
time.sleep(600)
"""


def _names(pids):
    from baselines.sweep.reaper import _cmdline

    return [_cmdline(pid) for pid in pids]


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the reaper reads /proc")
def test_a_killed_driver_leaves_no_process_of_its_cluster():
    """SIGKILL the driver of a local cluster: within a few seconds none of the cluster's processes is left."""
    import signal
    import subprocess
    import time

    ray = pytest.importorskip("ray")
    from baselines.sweep.reaper import cluster_processes, still_running

    ray_dir = str(Path(ray.__file__).parent)
    driver = subprocess.Popen([sys.executable, "-c", _DRIVER], stdout=subprocess.PIPE, text=True,
                              cwd=Path(__file__).resolve().parent.parent)
    try:
        assert driver.stdout.readline().strip() == "ready"
        deadline = time.monotonic() + 30.0  # the raylet starts its agents after ray.init returns
        while time.monotonic() < deadline:
            cluster = cluster_processes(driver.pid, ray_dir)
            if any("DashboardAgent" in n for n in _names(cluster)):
                break
            time.sleep(0.2)
        names = _names(cluster)
        # the processes that outlived a killed driver before the reaper, among the cluster's
        assert any("DashboardAgent" in n for n in names) and any("raylet" in n for n in names), names
        time.sleep(0.5)  # the reaper has noted them (it scans every 0.2 s)
    finally:
        driver.send_signal(signal.SIGKILL)
        driver.wait()
    deadline = time.monotonic() + 5.0
    while still_running(cluster) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert still_running(cluster) == [], _names(still_running(cluster))


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the reaper reads /proc")
def test_disconnect_leaves_no_process_of_the_cluster(cluster):
    """After a clean shutdown of a local cluster nothing of it runs, the reaper included."""
    import os

    from baselines.sweep import run
    from baselines.sweep.reaper import cluster_processes, still_running

    ray_dir = str(Path(cluster.__file__).parent)
    processes = cluster_processes(os.getpid(), ray_dir)
    reaper = run._reaper
    assert processes and reaper is not None
    run.disconnect()
    try:
        assert still_running(processes) == [] and reaper.poll() is not None
    finally:
        run.start_local_ray(2)  # the module's cluster back for the tests after this one
