"""A regular (non-editable) install runs the main job from another folder: shipped agents and the
shipped minimum-time bound are package data, found through importlib.resources, not read from a clone."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_wheel_install_runs_the_comparison_elsewhere(tmp_path: Path) -> None:
    wheel_dir, site, work = tmp_path / "wheel", tmp_path / "site", tmp_path / "work"
    work.mkdir()
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run([*pip, "wheel", "--no-deps", "--no-build-isolation", "-w", str(wheel_dir), str(ROOT)], check=True,
                   cwd=tmp_path)
    (wheel,) = wheel_dir.glob("ssap-*.whl")
    subprocess.run([*pip, "install", "--no-deps", "--target", str(site), str(wheel)], check=True, cwd=tmp_path)
    # the installed copy first on the path; the clone not on it at all (the editable finder of the dev
    # venv comes after the path entries)
    env = {**os.environ, "PYTHONPATH": str(site)}
    code = ("import training, baselines, ssap_env, sys; "
            "assert all(m.__file__.startswith(sys.argv[1]) for m in (training, baselines, ssap_env)), "
            "[training.__file__, baselines.__file__, ssap_env.__file__]")
    subprocess.run([sys.executable, "-c", code, str(site)], check=True, cwd=work, env=env)
    done = subprocess.run([sys.executable, "-m", "training.compare", "--episodes", "2", "--quiet", "--out", "out"],
                          cwd=work, env=env, capture_output=True, text=True, check=False, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    summary = json.loads((work / "out" / "summary.json").read_text())
    assert {"analytic", "precision_sac", "residual_ppo"} <= set(summary["policies"])  # shipped agents found
    assert summary["ceiling"] is not None and "baselines/optimal/data" in summary["ceiling"]["source"]
