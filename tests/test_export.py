"""ONNX export and the flight loop: the file acts as the SB3 agent, flies to the same t_f, and says what it is.

Two agents are exported once per module (a SAC on the Precision interface and the residual PPO, whose
analytic part stays outside the network); the slow tests export every shipped agent and check 10,000
observations and 100 starts each.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("onnxruntime")
onnx = pytest.importorskip("onnx")

from ssap_env.layout import OBSERVATIONS  # noqa: E402
from training import export, flight  # noqa: E402
from training.loading import load_agent  # noqa: E402

FAST = ("precision_ppo", "residual_ppo")
# every shipped agent whose episodes end by success within a few hundred steps (ppo and sac never meet the paper's
# criterion, so 100 of their episodes are 300,000 steps; realistic/dr_precision_ppo hovers at the criterion, where
# 1e-7 in an action can move the first step inside it by one period)
FINISHING = ("precision_ppo", "precision_sac", "residual_ppo", "hmax1/residual_ppo")
# agents whose first entry into the criterion moves with the last bits of an action: the SB3 agent itself gives
# another t_f on a few of 100 starts when torch's batch size changes (precision_sac since its hold fine-tune: 7 of
# 100 between batch 1 and batch 100); for these the ONNX file must not differ from SB3 more than SB3 from itself
EDGE = ("precision_sac",)


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    import torch

    torch.set_num_threads(1)
    root = tmp_path_factory.mktemp("exported")
    for name in FAST:
        export.export_agent(name, root / name, check_observations=1000)
    return {name: root / name for name in FAST}


def _tf_equal(a: Any, b: Any) -> bool:
    return bool(np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True))


@pytest.mark.parametrize("name", FAST)
def test_actions_equal_sb3_on_1000_observations(exported: dict[str, Path], name: str) -> None:
    interface = json.loads((exported[name] / "interface.json").read_text())
    check = interface["network"]["check"]
    assert check["observations"] == 1000 and check["max_abs_diff_vs_sb3"] <= 1e-5
    # the whole action, the analytic part of a residual agent included, on fresh observations
    agent = load_agent(name)
    obs = flight.record_observations(agent, 1000, seed=77)
    starts = np.ones(len(obs), dtype=bool)
    ours = flight.OnnxController(exported[name]).act(obs, starts)
    theirs, _ = agent.predict(obs, None, starts)
    assert ours.dtype == np.float32 and ours.shape == (1000, 2)
    assert np.max(np.abs(ours - theirs)) <= 1e-5


@pytest.mark.parametrize("name", FAST)
def test_flight_loop_gives_the_sb3_t_f(exported: dict[str, Path], name: str) -> None:
    """The flight loop's path (one env, batch 1, one call per period) against the SB3 agent on 10 starts."""
    controller = flight.OnnxController(exported[name])
    i = controller.interface
    seeds = list(range(12345, 12355))
    ours = flight.run_episodes(controller.act, i["env_id"], i["env_kwargs"], seeds, parallel=1)
    theirs = flight.run_episodes(flight.SB3Controller(load_agent(name)).act, i["env_id"], i["env_kwargs"], seeds,
                                 parallel=10)
    assert np.isfinite(ours["t_f"]).all() and _tf_equal(ours["t_f"], theirs["t_f"])
    assert len(controller.onnx_ns) == len(controller.step_ns) == int(ours["steps"].sum())


def test_interface_says_what_the_file_is(exported: dict[str, Path]) -> None:
    for name, folder in exported.items():
        i = json.loads((folder / "interface.json").read_text())
        card = load_agent(name).card
        assert i["schema"] == export.SCHEMA and i["card_commit"] == card["git_commit"]
        # the task's keywords; how training episodes ended (hold_time, hold_bonus) listed apart
        assert i["env_id"] == card["env_id"]
        assert {**i["env_kwargs"], **i["training_only_env_kwargs"]} == card["env_kwargs"]
        assert not set(i["env_kwargs"]) & set(export.TRAINING_ONLY)
        assert i["control_period_s"] == 0.5 and i["max_episode_steps"] == 3000
        layout = OBSERVATIONS[card["env_kwargs"].get("observation", "standard")]
        fields = i["observation"]["fields"]
        assert [f["name"] for f in fields] == list(layout.names)
        assert [f["index"][0] for f in fields] == [layout.offsets[n] for n in layout.names]
        assert fields[-1]["index"][1] == layout.size - 1 == i["observation"]["size"] - 1
        assert all(f["unit"] and (f["si_per_unit"] is not None or f.get("symlog")) for f in fields)
        assert i["action"]["mode"] == card["env_kwargs"].get("action_mode", "momentum")
        assert (i["residual"] is not None) == bool(card["residual"])
        assert i["network"]["sha256"] == export._sha256(folder / "policy.onnx")
        model = onnx.load(str(folder / "policy.onnx"))
        (inp,), (out,) = model.graph.input, model.graph.output
        dims = [d.dim_param or d.dim_value for d in inp.type.tensor_type.shape.dim]
        assert (inp.name, dims) == ("obs", ["batch", layout.size])
        assert out.name == "action" and [d.dim_param or d.dim_value for d in out.type.tensor_type.shape.dim] == \
            ["batch", 2]
        assert sorted(p.name for p in folder.iterdir()) == ["interface.json", "interface.md", "policy.onnx"]
        assert ("**Residual agent**" in (folder / "interface.md").read_text()) == (i["residual"] is not None)


def test_the_graph_clips_to_the_env_bounds(exported: dict[str, Path]) -> None:
    """Observations far outside the training range still give actions inside [-1, 1], batch of any size."""
    session = export.session(exported["residual_ppo"] / "policy.onnx")
    obs = np.random.default_rng(0).normal(0, 50, size=(257, 30)).astype(np.float32)
    action = session.run(["action"], {"obs": obs})[0]
    assert action.shape == (257, 2) and action.dtype == np.float32 and np.abs(action).max() <= 1.0


@pytest.mark.parametrize("runtime", ["numpy", "numba"])
@pytest.mark.parametrize("name", FAST)
def test_numpy_and_numba_runtimes_compute_the_onnx_graph(exported: dict[str, Path], name: str, runtime: str) -> None:
    """NumPy (or the compiled MLP) and ONNX Runtime on the same file: the same actions to float32 rounding at
    batch 1 and in a batch, on closed-loop observations and far outside them (clipped to the bounds), in the
    flight loop to the same t_f."""
    from training.numba_policy import NumbaPolicy
    from training.numpy_policy import NumpyPolicy, one_blas_thread

    path = exported[name] / "policy.onnx"
    ours, session = (NumpyPolicy if runtime == "numpy" else NumbaPolicy)(path), export.session(path)
    rng = np.random.default_rng(1)
    closed_loop = flight.record_observations(load_agent(name), 300, seed=5)
    wild = rng.normal(0, 50, size=(257, closed_loop.shape[1])).astype(np.float32)
    with one_blas_thread():
        for obs in (closed_loop, wild):
            theirs = session.run(["action"], {"obs": obs})[0]
            batch = ours(obs)
            single = np.concatenate([ours(o[None]) for o in obs])
            assert batch.dtype == single.dtype == np.float32 and batch.shape == single.shape == theirs.shape
            assert np.max(np.abs(batch - theirs)) <= 1e-5 and np.max(np.abs(single - theirs)) <= 1e-5
        assert np.abs(ours(wild)).max() <= 1.0
    with pytest.raises(ValueError, match=r"float32 of shape \(batch, \d+\)"):
        ours(closed_loop.astype(np.float64))
    controller = flight.OnnxController(exported[name], runtime=runtime)
    i = controller.interface
    seeds = list(range(12345, 12350))
    with flight.one_thread(runtime):
        got = flight.run_episodes(controller.act, i["env_id"], i["env_kwargs"], seeds)
    want = flight.run_episodes(flight.OnnxController(exported[name]).act, i["env_id"], i["env_kwargs"], seeds)
    assert np.isfinite(got["t_f"]).all() and _tf_equal(got["t_f"], want["t_f"])


def test_fast_tanh_is_within_3_5e_7_of_tanh() -> None:
    from training.numba_policy import fast_tanh

    x = np.linspace(-12.0, 12.0, 240_001, dtype=np.float32)
    x = np.concatenate([x, np.float32([0.0, -0.0, 1e-30, 3.9e-4, 4.1e-4, 7.9, 8.0, 1e30, -1e30])])
    got = np.array([fast_tanh(v) for v in x], dtype=np.float32)
    assert got.dtype == np.float32 and np.max(np.abs(got.astype(np.float64) - np.tanh(x.astype(np.float64)))) < 3.5e-7
    # bounded, odd, and monotone up to its error (near |tanh| = 1 the rational form wiggles by a few ulps)
    assert np.all(np.abs(got) <= 1.0) and np.diff(got[:240_001]).min() >= -2 * 3.5e-7
    np.testing.assert_array_equal(got[:240_001], -got[:240_001][::-1])


def _one_node_graph(tmp_path: Path, op: str) -> Path:
    """A policy.onnx of one ``op`` node from obs (batch, 2) to action (batch, 2)."""
    from onnx import TensorProto, helper

    graph = helper.make_graph([helper.make_node(op, ["obs"], ["action"])], "g",
                              [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", 2])],
                              [helper.make_tensor_value_info("action", TensorProto.FLOAT, ["batch", 2])])
    onnx.save(helper.make_model(graph), str(tmp_path / "policy.onnx"))
    return tmp_path / "policy.onnx"


def test_numba_runtime_refuses_a_graph_that_is_not_an_mlp_actor(tmp_path: Path) -> None:
    from training.numba_policy import NumbaPolicy

    with pytest.raises(export.UsageError, match=r"not an MLP actor .*\['Tanh'\].*--runtime numpy or onnx"):
        NumbaPolicy(_one_node_graph(tmp_path, "Tanh"))


def test_numpy_runtime_refuses_an_operator_it_does_not_evaluate(tmp_path: Path) -> None:
    from training.numpy_policy import NumpyPolicy

    with pytest.raises(export.UsageError, match=r"operators \['Softmax'\] are not evaluated by the NumPy runtime"):
        NumpyPolicy(_one_node_graph(tmp_path, "Softmax"))


def test_flight_command_reports_latency_and_the_budget(exported: dict[str, Path], tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    folder = exported["precision_ppo"]
    assert flight.main([str(folder), "--episodes", "2", "--out", str(tmp_path / "a")]) == 0
    s = json.loads((tmp_path / "a" / "summary.json").read_text())
    (r,) = s["runs"]
    assert r["episodes"] == 2 and r["successes"] == 2 and len(r["t_f"]) == 2 and r["calls"] == sum(r["steps"])
    for key in ("onnx_us", "controller_us"):
        assert 0 < r[key]["p50"] <= r[key]["p99"] <= r[key]["max"]
    assert r["fits"] == (r["controller_us"]["max"] <= 1000)
    assert "fits 1000 µs" in (tmp_path / "a" / "report.md").read_text()
    # a budget no call can meet, and a loop paced at 100x real time
    assert flight.main([str(folder), "--episodes", "1", "--budget-us", "0.001", "--realtime", "100",
                        "--out", str(tmp_path / "b")]) == 0
    (r,) = json.loads((tmp_path / "b" / "summary.json").read_text())["runs"]
    assert r["fits"] is False and r["missed_deadlines"] is not None and r["t_f"] == s["runs"][0]["t_f"][:1]
    assert "**no**" in capsys.readouterr().out
    # the same flight through the NumPy runtime: the same episodes, its name in the report
    assert flight.main([str(folder), "--episodes", "2", "--runtime", "numpy", "--out", str(tmp_path / "c")]) == 0
    (r,) = json.loads((tmp_path / "c" / "summary.json").read_text())["runs"]
    assert r["runtime"] == "numpy" and r["t_f"] == s["runs"][0]["t_f"] and s["runs"][0]["runtime"] == "onnx"
    assert "| numpy |" in (tmp_path / "c" / "report.md").read_text()
    assert flight.main([str(folder), "--episodes", "2", "--runtime", "numba", "--out", str(tmp_path / "d")]) == 0
    (r,) = json.loads((tmp_path / "d" / "summary.json").read_text())["runs"]
    assert r["runtime"] == "numba" and r["t_f"] == s["runs"][0]["t_f"]


@pytest.mark.parametrize("argv, names", [
    (["export", "nope", "--out", "X"], ("AGENT", "'nope'", "allowed: all, hmax1/residual_ppo")),
    (["flight", "missing-dir"], ("DIR", "missing-dir", "not a folder")),
    (["flight", "EMPTY"], ("DIR", "policy.onnx or interface.json", "training.export")),
    (["flight", "GOOD", "--episodes", "0"], ("--episodes", "0", ">= 1")),
    (["flight", "GOOD", "--budget-us", "0"], ("--budget-us", "0", "> 0")),
    (["flight", "GOOD", "--budget-us", "nan"], ("--budget-us", "nan", "> 0")),
])
def test_bad_input_is_one_error_line(exported: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                     argv: list[str], names: tuple[str, ...]) -> None:
    (tmp_path / "EMPTY").mkdir()
    where = {"EMPTY": str(tmp_path / "EMPTY"), "GOOD": str(exported["precision_ppo"]), "X": str(tmp_path / "x")}
    command, *args = [where.get(a, a) for a in argv]
    main = export.main if command == "export" else flight.main
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1, err
    for fragment in names:
        assert fragment in err, (fragment, err)


def test_a_changed_file_is_refused(exported: dict[str, Path], tmp_path: Path) -> None:
    import shutil

    folder = tmp_path / "copy"
    shutil.copytree(exported["precision_ppo"], folder)
    with (folder / "policy.onnx").open("ab") as f:
        f.write(b"\0")
    with pytest.raises(export.UsageError, match="sha256"):
        flight.load_interface(folder)


def test_missing_extra_names_the_install(monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "onnxruntime", None)  # import of it raises ImportError
    with pytest.raises(ImportError, match=r"pip install -e '\.\[export\]'"):
        export.require("onnxruntime")
    assert export.main(["precision_sac", "--out", str(tmp_path)]) == 2
    assert "export extra" in capsys.readouterr().err


# ----------------------------------------------------------------------------- every shipped agent (slow)


@pytest.mark.slow
@pytest.mark.parametrize("name", export.shipped_agents())
def test_every_agent_matches_on_10000_observations(tmp_path: Path, name: str) -> None:
    import torch

    torch.set_num_threads(1)
    i = export.export_agent(name, tmp_path, check_observations=10_000)  # raises past 1e-5
    assert i["network"]["check"]["max_abs_diff_vs_sb3"] <= 1e-5


@pytest.mark.slow
@pytest.mark.parametrize("name", FINISHING)
def test_onnx_episodes_give_the_sb3_t_f_on_100_starts(tmp_path: Path, name: str) -> None:
    import torch

    torch.set_num_threads(1)
    export.export_agent(name, tmp_path, check_observations=0)
    controller = flight.OnnxController(tmp_path)
    i = controller.interface
    seeds = list(range(12345, 12445))
    ours = flight.run_episodes(controller.act, i["env_id"], i["env_kwargs"], seeds, parallel=100)
    theirs = flight.run_episodes(flight.SB3Controller(load_agent(name)).act, i["env_id"], i["env_kwargs"], seeds,
                                 parallel=100)
    assert np.isfinite(ours["t_f"]).sum() >= 95
    if name not in EDGE:
        assert _tf_equal(ours["t_f"], theirs["t_f"])
        return
    itself = flight.run_episodes(flight.SB3Controller(load_agent(name)).act, i["env_id"], i["env_kwargs"], seeds,
                                 parallel=1)

    def differ(a: Any, b: Any) -> int:
        return int(np.sum(~((a == b) | (np.isnan(a) & np.isnan(b)))))

    # measured: ONNX vs SB3 (batch 100) 6 of 100, SB3 batch 1 vs batch 100 7 of 100
    assert differ(ours["t_f"], theirs["t_f"]) <= differ(itself["t_f"], theirs["t_f"]) + 2


def test_shipped_agents_are_the_card_folders() -> None:
    assert set(export.shipped_agents()) >= {"ppo", "sac", "precision_ppo", "precision_sac", "residual_ppo",
                                             "realistic/dr_precision_ppo", "hmax1/residual_ppo"}
    assert set(FINISHING) <= set(export.shipped_agents())


def test_every_observation_field_has_a_unit() -> None:
    for layout in OBSERVATIONS.values():
        assert set(layout.names) <= set(export._UNITS), set(layout.names) - set(export._UNITS)


# ----------------------------------------------------------------------------- a gated pair (training.imitation.gated)


def _pair(root: Path, capture_deg: float) -> Path:
    """A gated agent folder from two shipped agents of the same observation (the test needs the format, not skill)."""
    import shutil

    from training.loading import AGENTS_DIR

    pair = root / "pair"
    for part, name in (("slew", "precision_ppo"), ("capture", "precision_sac")):
        shutil.copytree(AGENTS_DIR / name, pair / part)
    slew = json.loads((pair / "slew" / "card.json").read_text())
    card = {"policy": "gated", "algo": "ppo", "residual": False, "env_id": slew["env_id"],
            "env_kwargs": slew["env_kwargs"], "capture_deg": capture_deg, "slew": "slew", "capture": "capture",
            "git_commit": slew["git_commit"], "command": "a test pair"}
    (pair / "card.json").write_text(json.dumps(card))
    return pair


def _every_runtime_acts_as(out: Path, obs: Any, theirs: Any) -> None:
    """Each runtime of the exported folder gives the agent's actions, in a batch and one row at a time."""
    for runtime in flight.RUNTIMES:
        controller = flight.OnnxController(out, runtime=runtime)
        starts = np.ones(len(obs), dtype=bool)
        batch = controller.act(obs, starts)
        single = np.concatenate([controller.act(o[None], starts[:1]) for o in obs])
        assert np.max(np.abs(batch - theirs)) <= 1e-5 and np.max(np.abs(single - theirs)) <= 1e-5, runtime


def test_a_gated_pair_exports_both_networks_and_flies_as_the_pair(tmp_path: Path) -> None:
    """Two files and the gate in interface.json; every runtime picks the network the pair picks, at batch 1 and in a
    batch that straddles the gate, and flies to the pair's t_f; a changed capture.onnx is refused."""
    import torch

    torch.set_num_threads(1)
    pair = _pair(tmp_path, capture_deg=90.0)  # starts lie on both sides of 90 deg
    out = tmp_path / "exported"
    i = export.export_agent(str(pair), out, check_observations=300)
    assert i["gate"]["capture_deg"] == 90.0 and i["gate"]["index"] == [30, 32]
    assert i["network"]["check"]["max_abs_diff_vs_sb3"] <= 1e-5 and (out / "capture.onnx").is_file()
    assert i["gate"]["network"]["sha256"] != i["network"]["sha256"]
    assert "Gated pair" in (out / "interface.md").read_text()
    agent = load_agent(pair)
    obs = flight.record_observations(agent, 300, seed=3)
    inside = agent.inside(obs)
    assert inside.any() and (~inside).any()
    theirs, _ = agent.predict(obs)
    np.testing.assert_array_equal(theirs[inside], agent.capture.predict(obs[inside])[0])
    _every_runtime_acts_as(out, obs, theirs)
    seeds = list(range(12345, 12350))
    controller = flight.OnnxController(out, runtime="numba")
    got = flight.run_episodes(controller.act, i["env_id"], i["env_kwargs"], seeds)
    want = flight.run_episodes(flight.SB3Controller(agent).act, i["env_id"], i["env_kwargs"], seeds, parallel=5)
    assert _tf_equal(got["t_f"], want["t_f"]) and np.isfinite(got["t_f"]).any()
    (out / "capture.onnx").write_bytes((out / "capture.onnx").read_bytes() + b"\0")
    with pytest.raises(export.UsageError, match="capture.onnx has sha256"):
        flight.OnnxController(out)


def test_three_gated_networks_export_and_fly_as_the_agent(tmp_path: Path) -> None:
    """A capture part that is itself gated (training.imitation.gated --inner): hold.onnx inside the inner gate,
    capture.onnx between the gates, policy.onnx outside; every runtime picks what the agent picks."""
    import shutil

    import torch

    from training.loading import AGENTS_DIR

    torch.set_num_threads(1)
    pair = _pair(tmp_path, capture_deg=90.0)
    inner = pair / "inner"
    shutil.move(str(pair / "capture"), str(inner / "fast"))
    shutil.copytree(AGENTS_DIR / "precision_ppo", inner / "hold")
    card = json.loads((pair / "card.json").read_text())
    (inner / "card.json").write_text(json.dumps({**card, "capture_deg": 45.0, "slew": "fast", "capture": "hold"}))
    (pair / "card.json").write_text(json.dumps({**card, "capture": "inner", "inner_deg": 45.0}))
    out = tmp_path / "exported"
    i = export.export_agent(str(pair), out, check_observations=300)
    assert i["gate"]["inner"]["capture_deg"] == 45.0 and (out / "hold.onnx").is_file()
    assert i["network"]["check"]["max_abs_diff_vs_sb3"] <= 1e-5 and "hold.onnx" in i["gate"]["env_action"]
    agent = load_agent(pair)
    obs = flight.record_observations(agent, 300, seed=3)
    from training.imitation.bc import capture_angle_rad

    theta = np.degrees(capture_angle_rad(obs))
    assert (theta < 45).any() and ((theta >= 45) & (theta < 90)).any() and (theta >= 90).any()
    theirs, _ = agent.predict(obs)
    _every_runtime_acts_as(out, obs, theirs)
    (out / "hold.onnx").write_bytes((out / "hold.onnx").read_bytes() + b"\0")
    with pytest.raises(export.UsageError, match="hold.onnx has sha256"):
        flight.OnnxController(out)


def test_a_merged_ensemble_runs_as_its_members() -> None:
    """split_members: the merged layers (columns side by side, hidden blocks on the diagonal, the output averaged)
    back as the members, whose summed outputs through mlp_forward are the merged network's; a dense network
    stays one member."""
    from training.numba_policy import mlp_forward, split_members

    rng = np.random.default_rng(4)
    n_obs, h, blocks = 30, 16, 3
    members = [[(rng.normal(0, 0.3, (n_obs, h)), rng.normal(0, 0.1, h)), (rng.normal(0, 0.3, (h, h)),
                rng.normal(0, 0.1, h)), (rng.normal(0, 0.3, (h, 2)), rng.normal(0, 0.1, 2))] for _ in range(blocks)]
    members = [[(w.astype(np.float32), b.astype(np.float32)) for w, b in m] for m in members]
    hidden = np.zeros((h * blocks, h * blocks), np.float32)
    for k, m in enumerate(members):
        hidden[k * h:(k + 1) * h, k * h:(k + 1) * h] = m[1][0]
    merged = [(np.concatenate([m[0][0] for m in members], axis=1), np.concatenate([m[0][1] for m in members])),
              (hidden, np.concatenate([m[1][1] for m in members])),
              (np.concatenate([m[2][0] for m in members], axis=0) / blocks, np.mean([m[2][1] for m in members], 0))]
    split = split_members(merged)
    assert len(split) == blocks and split[1][1][0].shape == (h, h)
    np.testing.assert_array_equal(split[2][1][0], members[2][1][0])
    assert len(split_members(members[0])) == 1  # dense: itself

    def run(nets: list) -> np.ndarray:
        width = max(n_obs, *(w.shape[1] for w, _ in nets[0]))
        weights = np.zeros((len(nets), 3, width, width), np.float32)
        biases = np.zeros((len(nets), 3, width), np.float32)
        for k, net in enumerate(nets):
            for la, (w, b) in enumerate(net):
                weights[k, la, :w.shape[0], :w.shape[1]], biases[k, la, :b.size] = w, b
        sizes = [n_obs, *(w.shape[1] for w, _ in nets[0])]
        ints = np.array([1, 0, 0, *sizes], dtype=np.int64)
        norm = np.concatenate([np.zeros(2 * n_obs), [-10.0, 10.0]])
        ends = np.array([[0, 0], [1, 1], [-5, -5], [5, 5]], dtype=np.float32)
        out = np.empty((64, 2), np.float32)
        mlp_forward(obs, weights, biases, ints, norm, ends, np.zeros((4, width), np.float32), out)
        return out

    obs = rng.normal(0, 1, size=(64, n_obs)).astype(np.float32)
    dense, by_member = run([merged]), run(split)
    np.testing.assert_allclose(by_member, dense, atol=2e-6)
    assert np.abs(dense).max() > 0.1 and np.abs(dense).max() < 5  # not clipped: the sums themselves compared
