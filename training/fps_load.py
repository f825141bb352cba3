"""PPO's speed with one core busy: ``python -m training.fps_load [--rounds K] [--timesteps N] [--out DIR]``.

The training path of the "threads under load" check: another process keeps one core busy
while ``python -m training.train --algo ppo`` runs with the default settings (the env kernel's
``threads="auto"``) and with ``SSAP_THREADS=1``, alternately, each run in a fresh process, K
rounds. Each round prints both FPS (learning only, from the run's card), their ratio and which
kernel the training env ended on and why (the card's ``env_kernel``). The goal: the default
keeps >= 0.9 of the one-thread FPS in every round. With ``--out``: ``fps_load.md`` and
``fps_load.json``.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from ssap_env.threads import format_switches
from ssap_env.tools.bench import LOAD_GOAL, busy_loop

__all__ = ["main"]

def _run(setting: str, timesteps: int, folder: Path) -> dict[str, Any]:
    env = {**os.environ, "SSAP_THREADS": setting}
    cmd = [sys.executable, "-m", "training.train", "--algo", "ppo", "--env", "UnderactuatedPointing-v0", "--seed",
           "0", "--timesteps", str(timesteps), "--eval-freq", "0", "--eval-episodes", "2", "--out", str(folder),
           "--no-progress-bar"]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise SystemExit(f"training with SSAP_THREADS={setting} failed:\n{done.stderr[-3000:]}")
    card: dict[str, Any] = json.loads((folder / "card.json").read_text())
    return card


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m training.fps_load", description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3, help="rounds of default against SSAP_THREADS=1")
    parser.add_argument("--timesteps", type=int, default=300_000, help="PPO steps per run (default 300,000)")
    parser.add_argument("--out", type=Path, default=None, help="folder for fps_load.md and fps_load.json")
    args = parser.parse_args(argv)
    if args.rounds < 1:
        parser.error(f"--rounds must be a positive integer, got {args.rounds}")
    if args.timesteps < 8192:
        parser.error(f"--timesteps must be at least one PPO update (8192), got {args.timesteps}")
    lines = [f"PPO on UnderactuatedPointing-v0 (committed hyperparameters, 64 envs), {args.timesteps:,} steps per "
             f"run, {os.cpu_count()} CPUs; another process keeps one core busy; each run in a fresh process"]
    print(lines[0], flush=True)
    rounds: list[dict[str, Any]] = []
    stop = mp.Event()
    busy = mp.Process(target=busy_loop, args=(stop,), daemon=True)
    busy.start()
    t0 = time.perf_counter()
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for k in range(args.rounds):
                got = {s: _run(s, args.timesteps, Path(tmp) / f"r{k}_{s}") for s in ("auto", "1")}
                fps = {s: float(c["throughput"]["fps_without_eval"]) for s, c in got.items()}
                choice = got["auto"].get("env_kernel") or {}
                ratio = fps["auto"] / fps["1"]
                rounds.append({"fps_default": fps["auto"], "fps_threads_1": fps["1"], "ratio": ratio,
                               "env_kernel": choice})
                line = (f"round {k + 1}: default {fps['auto']:,.0f} FPS, SSAP_THREADS=1 {fps['1']:,.0f} FPS, ratio "
                        f"{ratio:.2f}; the training env ended on {choice.get('mode', '?')} "
                        f"({choice.get('why', '?')}; switches: {format_switches(choice)})")
                print(line, flush=True)
                lines.append(line)
    finally:
        stop.set()
        busy.join()
    worst = min(r["ratio"] for r in rounds)
    lines.append(f"worst round: {worst:.2f} of the one-thread FPS (goal >= {LOAD_GOAL:g} in every round: "
                 f"{'met' if worst >= LOAD_GOAL else 'NOT met'}); {time.perf_counter() - t0:.0f} s")
    print(lines[-1])
    if args.out is not None:
        from ssap_env.files import atomic_write_text

        args.out.mkdir(parents=True, exist_ok=True)
        cmd = " ".join(["python -m training.fps_load", *(sys.argv[1:] if argv is None else argv)])
        atomic_write_text(args.out / "fps_load.md", f"`{cmd}`\n\n```\n" + "\n".join(lines) + "\n```\n")
        atomic_write_text(args.out / "fps_load.json", json.dumps(
            {"timesteps": args.timesteps, "goal": LOAD_GOAL, "rounds": rounds, "worst_ratio": worst}, indent=2) + "\n")
        print(f"wrote {args.out / 'fps_load.md'} and fps_load.json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
