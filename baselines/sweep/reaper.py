"""The local Ray cluster's reaper: no process of it outlives the driver that started it, however the driver ends.

Ray's gcs_server and raylet exit with their driver, but when the driver is killed (SIGKILL, OOM) the raylet's
DashboardAgent and RuntimeEnvAgent were still running 30 s later, orphans of the init process.
:func:`baselines.sweep.run.start_local_ray` starts this script before the cluster, in its own session, reading a
pipe whose only writer is the driver. While the pipe is open the reaper notes, every 0.2 s, the cluster's
processes: the driver's children that run Ray's own programs (their command line is under Ray's package folder)
and everything below them. End of file on the pipe means the driver shut Ray down or died; the reaper then kills
every noted process still running (the same PID with the same start time) and exits. Processes are told apart by
their parentage because Ray's workers and agents rewrite their command line and environment (``ray::IDLE``).
Linux only (it reads ``/proc``); elsewhere it exits at once. Run as a file
(``python reaper.py DRIVER_PID RAY_PACKAGE_DIR``): it imports the standard library only.
"""

from __future__ import annotations

import os
import select
import signal
import sys
import time

__all__ = ["process_table", "cluster_processes", "still_running", "reap"]

#: how often the cluster's processes are noted while the driver lives (s)
SCAN_PERIOD_S = 0.2


def process_table() -> dict[int, tuple[int, int]]:
    """Every live process: PID -> (parent PID, start time in clock ticks since boot)."""
    table = {}
    for name in os.listdir("/proc"):
        if not name.isdigit():
            continue
        try:
            with open(f"/proc/{name}/stat", "rb") as f:
                fields = f.read().rsplit(b")", 1)[1].split()  # after "pid (comm)": the name may hold spaces
        except OSError:
            continue
        table[int(name)] = (int(fields[1]), int(fields[19]))
    return table


def _cmdline(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            return f.read().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


def cluster_processes(driver: int, ray_dir: str, table: dict[int, tuple[int, int]] | None = None) -> dict[int, int]:
    """The processes of the cluster ``driver`` started: PID -> start time (see the module docstring)."""
    table = process_table() if table is None else table
    children: dict[int, list[int]] = {}
    for pid, (parent, _) in table.items():
        children.setdefault(parent, []).append(pid)
    todo = [pid for pid in children.get(driver, []) if ray_dir in _cmdline(pid)]
    found = {}
    while todo:
        pid = todo.pop()
        if pid != os.getpid() and pid not in found:
            found[pid] = table[pid][1]
            todo.extend(children.get(pid, []))
    return found


def still_running(noted: dict[int, int]) -> list[int]:
    """The noted processes that still run (a reused PID has another start time)."""
    table = process_table()
    return [pid for pid, start in noted.items() if pid in table and table[pid][1] == start]


def reap(noted: dict[int, int], timeout_s: float = 10.0) -> int:
    """SIGKILL the noted processes until none is left (or ``timeout_s``); returns how many were killed."""
    killed: set[int] = set()
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        alive = still_running(noted)
        if not alive:
            break
        for pid in alive:
            try:
                os.kill(pid, signal.SIGKILL)
                killed.add(pid)
            except OSError:
                pass
        time.sleep(0.05)
    return len(killed)


def _main(driver: int, ray_dir: str) -> None:
    noted: dict[int, int] = {}
    pipe = sys.stdin.buffer.fileno()
    while True:
        readable, _, _ = select.select([pipe], [], [], SCAN_PERIOD_S)
        if readable and not os.read(pipe, 4096):
            break  # end of file: the driver closed the pipe, or died
        noted.update(cluster_processes(driver, ray_dir))
    noted.update(cluster_processes(driver, ray_dir))  # after a clean shutdown, whatever is still below the driver
    reap(noted)


if __name__ == "__main__":
    if len(sys.argv) != 3 or not sys.argv[1].isdigit():
        sys.exit("usage: python reaper.py DRIVER_PID RAY_PACKAGE_DIR")
    if os.path.isdir("/proc"):
        _main(int(sys.argv[1]), sys.argv[2])
