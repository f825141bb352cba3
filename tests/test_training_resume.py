"""Resuming training: after SIGKILL, past corrupt or incomplete checkpoints, and atomic checkpoint files."""

from __future__ import annotations

import csv
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest

from ssap_env.files import atomic_write
from training.checkpoints import check_checkpoint, last_checkpoint
from training.config import ConfigError
from training.train import main

ROOT = Path(__file__).resolve().parent.parent
# Short episodes (20 steps) keep evaluations and checkpoints cheap; no evaluations but the final one.
FAST = ["--env-kwargs", "time_limit:10", "--eval-episodes", "2", "--eval-freq", "0", "--no-progress-bar"]
ROLLOUT = 4 * 32  # PPO below: n_envs x n_steps env steps per rollout
PPO_YML = (ROOT / "tests" / "data" / "tiny_ppo.yml").read_text()  # 4 envs x 32 steps, as ROLLOUT says
SAC_YML = (ROOT / "tests" / "data" / "tiny_sac.yml").read_text()


def _args(out: Path, hp: Path, algo: str = "ppo") -> list[str]:
    return ["--algo", algo, "--out", str(out), "--hyperparams", str(hp), "--seed", "3",
            "--checkpoint-freq", str(ROLLOUT if algo == "ppo" else 100), *FAST]


@pytest.fixture(scope="module")
def ppo_run(tmp_path_factory) -> tuple[Path, Path]:
    """A finished 3-rollout PPO run with checkpoints at 128, 256 and 384 steps (copy it before changing it)."""
    folder = tmp_path_factory.mktemp("ppo")
    hp = folder / "ppo.yml"
    hp.write_text(PPO_YML)
    main([*_args(folder / "run", hp), "--timesteps", str(3 * ROLLOUT)])
    return folder / "run", hp


@pytest.fixture
def run(ppo_run, tmp_path) -> tuple[Path, Path]:
    out = tmp_path / "run"
    shutil.copytree(ppo_run[0], out)
    return out, ppo_run[1]


def _truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def _flip_bytes(path: Path) -> None:
    data = bytearray(path.read_bytes())
    middle = len(data) // 2
    data[middle:middle + 64] = bytes(b ^ 0xFF for b in data[middle:middle + 64])
    path.write_bytes(bytes(data))


def _csv_rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


NEWEST = "ckpt_384_steps"
# A cut zip may still open: on the central directory of the torch archive stored inside it.
BAD_ZIP = r"unreadable zip|CRC check failed|not an SB3 model"
CORRUPTIONS = {  # what happens to the newest checkpoint -> the reason the warning gives
    "truncated zip": (lambda d: _truncate(d / f"{NEWEST}.zip"), BAD_ZIP),
    "flipped zip bytes": (lambda d: _flip_bytes(d / f"{NEWEST}.zip"), BAD_ZIP),
    "no json (killed while saving)": (lambda d: (d / f"{NEWEST}.json").unlink(), r"incomplete: no"),
    "garbled json": (lambda d: (d / f"{NEWEST}.json").write_text('{"num_timesteps": 3'), r"unreadable"),
    "json of another step": (lambda d: (d / f"{NEWEST}.json").write_text('{"num_timesteps": 7, "wall_time_s": 1}'),
                             r"does not describe a checkpoint at 384 steps"),
    "truncated statistics": (lambda d: _truncate(d / "ckpt_vecnormalize_384_steps.pkl"),
                             r"unreadable ckpt_vecnormalize_384_steps\.pkl"),
    "missing statistics": (lambda d: (d / "ckpt_vecnormalize_384_steps.pkl").unlink(),
                           r"missing vecnormalize file"),
}


def test_checkpoint_files_are_complete_and_named_in_the_json(ppo_run):
    ckpt_dir = ppo_run[0] / "checkpoints"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # valid checkpoints: no warning
        path, meta = last_checkpoint(ckpt_dir)
    assert path.name == f"{NEWEST}.zip" and meta["num_timesteps"] == 384
    assert meta["files"] == {"vecnormalize": "ckpt_vecnormalize_384_steps.pkl"}
    assert sorted(p.name for p in ckpt_dir.glob("ckpt_*_steps.json")) == [
        "ckpt_128_steps.json", "ckpt_256_steps.json", "ckpt_384_steps.json"]
    assert not list(ppo_run[0].rglob(".*.tmp"))  # every temporary file was renamed into place


@pytest.mark.parametrize("corruption", list(CORRUPTIONS))
def test_corrupt_newest_checkpoint_falls_back_to_the_previous(run, corruption):
    ckpt_dir = run[0] / "checkpoints"
    corrupt, reason = CORRUPTIONS[corruption]
    corrupt(ckpt_dir)
    with pytest.raises(ValueError, match=reason):
        check_checkpoint(ckpt_dir / f"{NEWEST}.zip")
    with pytest.warns(RuntimeWarning, match=rf"skipping checkpoint .*{NEWEST}\.zip: .*({reason})") as record:
        path, meta = last_checkpoint(ckpt_dir)
    assert len(record) == 1, [str(w.message) for w in record]  # the previous checkpoint is valid
    assert path.name == "ckpt_256_steps.zip" and meta["num_timesteps"] == 256


def test_resume_past_a_corrupt_checkpoint_end_to_end(run):
    out, hp = run
    _truncate(out / "checkpoints" / f"{NEWEST}.zip")
    with pytest.warns(RuntimeWarning, match=rf"{NEWEST}\.zip: ({BAD_ZIP})"):
        card = main([*_args(out, hp), "--timesteps", str(4 * ROLLOUT), "--resume"])
    assert card["resumed_from"] == "ckpt_256_steps.zip"
    assert card["num_timesteps"] == 4 * ROLLOUT  # 256 + two rollouts
    assert int(float(_csv_rows(out / "logs/progress_256.csv")[0]["time/total_timesteps"])) == 256 + ROLLOUT
    check_checkpoint(out / "checkpoints" / f"{NEWEST}.zip")  # rewritten by the resumed run: valid again
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert last_checkpoint(out / "checkpoints")[0].name == "ckpt_512_steps.zip"


def test_all_checkpoints_corrupt_is_a_clear_error(run):
    out, hp = run
    ckpt_dir = out / "checkpoints"
    for zip_file in ckpt_dir.glob("ckpt_*_steps.zip"):
        _truncate(zip_file)
    with pytest.warns(RuntimeWarning, match="skipping checkpoint") as record:
        assert last_checkpoint(ckpt_dir) is None
    assert sorted(re.search(r"ckpt_\d+_steps\.zip", str(w.message)).group() for w in record) == [
        "ckpt_128_steps.zip", "ckpt_256_steps.zip", "ckpt_384_steps.zip"]
    with pytest.warns(RuntimeWarning), pytest.raises(
            ConfigError, match=rf"no complete checkpoint in {re.escape(str(ckpt_dir))} \(3 corrupt or incomplete"):
        main([*_args(out, hp), "--timesteps", str(4 * ROLLOUT), "--resume"])


@pytest.mark.slow  # end to end, > 10 s cold: the default suite keeps its budget
def test_sigkill_mid_run_then_resume(tmp_path):
    out, hp, log = tmp_path / "run", tmp_path / "ppo.yml", tmp_path / "first.log"
    hp.write_text(PPO_YML)
    cmd = [sys.executable, "-m", "training.train", *_args(out, hp)]
    env = {**os.environ, "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    with log.open("w") as sink:  # 10^6 steps take minutes: the run is surely killed mid-way
        proc = subprocess.Popen([*cmd, "--timesteps", "1000000"], cwd=ROOT, env=env, stdout=sink, stderr=sink)
    try:
        deadline = time.monotonic() + 60
        while not list((out / "checkpoints").glob("ckpt_*_steps.json")):
            assert proc.poll() is None, f"training exited early:\n{log.read_text()[-3000:]}"
            assert time.monotonic() < deadline, f"no checkpoint after 60 s:\n{log.read_text()[-3000:]}"
            time.sleep(0.02)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL  # killed, not finished
    # A json is written last, after its checkpoint's other files: the newest json marks the resume point.
    steps = max(int(re.search(r"ckpt_(\d+)_steps", p.name).group(1)) for p in out.glob("checkpoints/*.json"))
    assert steps % ROLLOUT == 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a newer zip without its json is skipped (the kill may hit mid-save)
        assert last_checkpoint(out / "checkpoints")[0].name == f"ckpt_{steps}_steps.zip"

    total = steps + 200  # not a rollout multiple
    done = subprocess.run([*cmd, "--timesteps", str(total), "--resume"], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-3000:]
    card = json.loads((out / "card.json").read_text())
    assert card["resumed_from"] == f"ckpt_{steps}_steps.zip" and card["timesteps"] == total
    # SB3's learn() collects whole rollouts until num_timesteps >= total: from `steps`, the first
    # rollout multiple past it, steps + 2 * 128 (steps + 128 < total <= steps + 256).
    assert card["num_timesteps"] == steps + 2 * ROLLOUT
    from stable_baselines3 import PPO

    assert PPO.load(out / "model.zip", device="cpu").num_timesteps == steps + 2 * ROLLOUT
    rows = _csv_rows(out / f"logs/progress_{steps}.csv")  # this invocation's log starts at the checkpoint
    assert [int(float(r["time/total_timesteps"])) for r in rows] == [steps + ROLLOUT, steps + 2 * ROLLOUT]
    assert check_checkpoint(out / f"checkpoints/ckpt_{steps + 2 * ROLLOUT}_steps.zip")["num_timesteps"] == \
        steps + 2 * ROLLOUT
    assert not list(out.rglob(".*.tmp"))  # stale temporary files of the killed run are cleared


def test_sac_fallback_resumes_without_the_pruned_replay_buffer(tmp_path):
    out, hp = tmp_path / "run", tmp_path / "sac.yml"
    hp.write_text(SAC_YML)
    main([*_args(out, hp, "sac"), "--timesteps", "200"])
    ckpt_dir = out / "checkpoints"
    assert [p.name for p in ckpt_dir.glob("ckpt_replay_buffer_*")] == ["ckpt_replay_buffer_200_steps.pkl"]
    # The pruned buffer is dropped from its json too, so the older checkpoint stays valid.
    assert check_checkpoint(ckpt_dir / "ckpt_100_steps.zip")["files"] == {
        "vecnormalize": "ckpt_vecnormalize_100_steps.pkl"}
    _truncate(ckpt_dir / "ckpt_replay_buffer_200_steps.pkl")
    with pytest.raises(ValueError, match=r"truncated ckpt_replay_buffer_200_steps\.pkl"):
        check_checkpoint(ckpt_dir / "ckpt_200_steps.zip")
    with pytest.warns(RuntimeWarning) as record:
        card = main([*_args(out, hp, "sac"), "--timesteps", "300", "--resume"])
    messages = [str(w.message) for w in record]
    assert any("ckpt_200_steps.zip: truncated" in m for m in messages)
    assert any("without a replay buffer" in m for m in messages)
    assert card["resumed_from"] == "ckpt_100_steps.zip" and card["num_timesteps"] == 300


def test_atomic_write_keeps_the_old_file_when_interrupted(tmp_path):
    target = tmp_path / "model.zip"
    target.write_text("old")

    def half_written(tmp: str) -> None:
        Path(tmp).write_text("ne")
        raise KeyboardInterrupt  # stands in for anything that stops the write half-way

    with pytest.raises(KeyboardInterrupt):
        atomic_write(target, half_written)
    assert target.read_text() == "old" and list(tmp_path.iterdir()) == [target]
    atomic_write(target, lambda tmp: Path(tmp).write_text("new"))
    assert target.read_text() == "new" and list(tmp_path.iterdir()) == [target]


def test_resumed_run_progress_bar_starts_at_the_resumed_step(run, capsys, monkeypatch):
    out, hp = run
    monkeypatch.setitem(sys.modules, "rich", None)  # plain tqdm, which writes to stderr
    args = [a for a in _args(out, hp) if a != "--no-progress-bar"]
    main([*args, "--timesteps", str(4 * ROLLOUT), "--resume"])
    bars = capsys.readouterr().err.replace(" ", "")
    assert f"{3 * ROLLOUT}/{4 * ROLLOUT}" in bars and f"{4 * ROLLOUT}/{4 * ROLLOUT}" in bars  # from 384 of 512
    assert f"0/{ROLLOUT}" not in bars


def test_resuming_a_complete_run_says_so_and_changes_nothing(run, capsys):
    out, hp = run
    before = (out / "card.json").read_text()
    card = main([*_args(out, hp), "--timesteps", str(3 * ROLLOUT), "--resume"])
    assert "already complete (384 steps >= --timesteps 384)" in capsys.readouterr().out
    assert (out / "card.json").read_text() == before and card["num_timesteps"] == 3 * ROLLOUT


def test_card_records_the_commit_read_when_training_started(run, monkeypatch):
    from training import train

    out, hp = run
    first = json.loads((out / "card.json").read_text())
    assert first["invocations"][0]["from_step"] == 0
    assert first["git_commit"] == first["invocations"][0]["git_commit"]
    calls: list[str] = []

    def later_commit() -> tuple[str, bool]:
        calls.append("git")
        return "f" * 40, True

    learn = train.learn

    def recording_learn(*a, **k):
        calls.append("learn")
        return learn(*a, **k)

    monkeypatch.setattr(train, "_git_commit", later_commit)
    monkeypatch.setattr(train, "learn", recording_learn)
    card = main([*_args(out, hp), "--timesteps", str(4 * ROLLOUT), "--resume"])
    assert calls == ["git", "learn"]  # read before training, not after
    # the card names the code that started the run; each invocation's commit is listed
    assert card["git_commit"] == first["git_commit"] and card["git_dirty"] == first["git_dirty"]
    assert [(i["from_step"], i["git_commit"], i["git_dirty"]) for i in card["invocations"]] == [
        (0, first["git_commit"], first["git_dirty"]), (3 * ROLLOUT, "f" * 40, True)]


def test_tensorboard_skipped_says_so(tmp_path, monkeypatch, capsys):
    from training import train

    monkeypatch.setitem(sys.modules, "torch.utils.tensorboard", None)  # `import` raises ImportError
    train._logger(tmp_path, 0, 0).close()
    err = capsys.readouterr().err
    assert "TensorBoard logs skipped" in err and "pip install 'ssap[tb]'" in err


def test_evaluations_scale_down_for_short_runs():
    from training.train import _evaluation_plan

    assert _evaluation_plan(20_000_000, 3000, None, None) == (100, 1_000_000)  # the full runs: as before
    episodes, freq = _evaluation_plan(1_000_000, 3000, None, None)
    assert episodes == 10 and 1_000_000 // freq == 11  # 11 evaluations of 10 episodes <= 1/3 of the steps
    assert _evaluation_plan(1000, 3000, None, None) == (10, 0)  # the final evaluation only
    assert _evaluation_plan(1000, 3000, 7, 100) == (7, 100)  # given values win
