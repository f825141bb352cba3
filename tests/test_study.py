"""Optuna studies of the training on a real 2-worker local Ray cluster: journal file and SQLite storage."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

pytest.importorskip("ray")
optuna = pytest.importorskip("optuna")

from training.study import StudyError, make_storage, parse_study_spec, run_study  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
TINY = {"name": "tiny", "algo": "ppo", "hyperparams": str(ROOT / "tests" / "data" / "tiny_ppo.yml"), "seeds": [0],
        "budgets": [128, 256], "eval_episodes": 2, "env_kwargs": {"time_limit": 10}, "n_trials": 2,
        "search": {"learning_rate": {"low": 1e-4, "high": 1e-3, "log": True}, "n_epochs": {"choices": [1, 2]}}}




def _check_study(out: Path, storage: str) -> None:
    study = optuna.load_study(study_name="tiny", storage=make_storage(storage))
    trials = [t for t in study.trials if t.state.is_finished()]
    assert len(trials) == 2 and {t.state.name for t in trials} <= {"COMPLETE", "PRUNED"}
    assert len({t.params["learning_rate"] for t in trials}) == 2  # the two tasks did not sample the same point
    for t in trials:
        card = json.loads((out / "trials" / f"trial_{t.number:04d}" / "trial.json").read_text())
        assert card["state"] == t.state.name and set(card["budgets"]) <= {"128", "256"}
        assert sorted(t.intermediate_values) == [int(b) for b in card["budgets"]]
        run_card = json.loads((out / card["runs"]["0"] / "card.json").read_text())
        assert run_card["num_timesteps"] >= int(max(card["budgets"], key=int))
    for name in ("summary.md", "summary.json", "study_tiny_budget.png", "best/model.zip", "best/card.json"):
        assert (out / name).exists(), name


def test_two_trial_study_on_a_journal_file(cluster, tmp_path):
    out = tmp_path / "journal"
    run_study(parse_study_spec(TINY), out, workers=2)
    assert (out / "study.journal").stat().st_size > 0
    _check_study(out, str(out / "study.journal"))
    # run again: the study already has its trials, nothing new is trained
    doc = run_study(parse_study_spec(TINY), out, workers=2)
    assert len(doc["trials"]) == 2


def test_two_trial_study_on_sqlite(cluster, tmp_path):
    out = tmp_path / "rdb"
    url = f"sqlite:///{tmp_path / 'study.db'}"
    run_study(parse_study_spec(TINY), out, storage=url, workers=2)
    assert not (out / "study.journal").exists()
    _check_study(out, url)


def test_multi_seed_run_trains_each_seed_once(cluster, tmp_path):
    raw = {k: v for k, v in TINY.items() if k not in ("search", "n_trials")}
    doc = run_study(parse_study_spec({**raw, "seeds": [0, 1], "budgets": [128]}), tmp_path / "seeds", workers=2)
    assert sorted(t["params"]["seed"] for t in doc["trials"]) == [0, 1]
    assert {t["state"] for t in doc["trials"]} == {"COMPLETE"}


def test_unreachable_address_writes_nothing(tmp_path):
    import socket

    from baselines.sweep.run import SweepError

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(SweepError, match="cannot reach a Ray cluster"):
        run_study(parse_study_spec(TINY), tmp_path / "out", address=f"127.0.0.1:{port}")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("change, match", [
    ({"budget": [1]}, r"unknown key 'budget'; did you mean 'budgets'"),
    ({"budgets": [256, 128]}, r"budgets must be increasing"),
    ({"metric": "succes_rate"}, r"metric must be one of"),
    ({"search": {"learning_rate": {"low": 1e-3, "high": 1e-4}}}, r"search.learning_rate: low < high"),
    ({"search": {"gamma": [0.9, 0.99]}}, r"search.gamma: \{low: a, high: b"),
    ({"hyperparams": "nope.yml"}, r"hyperparams: no such file"),
    ({"algo": "dqn"}, r"algo must be ppo or sac"),
    ({"env": "CartPole-v1"}, r"env must be one of"),
])
def test_bad_study_specs_name_the_problem(change, match):
    with pytest.raises(StudyError, match=match):
        parse_study_spec({**TINY, **change})
