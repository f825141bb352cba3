"""training.imitation.relabel: the expert's torque labels as momentum and increment actions."""

import json

import numpy as np
import pytest

from ssap_env.env import UnderactuatedPointingEnv
from ssap_env.params import SpacecraftParams
from training.imitation.relabel import main, relabel, servo_step

P = SpacecraftParams()
DT = 0.1


def _one_step(mode: str, action: np.ndarray, h0: np.ndarray) -> np.ndarray:
    env = UnderactuatedPointingEnv(action_mode=mode, control_period=DT, observation="precision")
    env.reset(seed=0, options={"rates": (0.0, 0.0, 0.0), "wheel_momentum": tuple(h0)})
    env.step(action)
    return env.state[7:9] - h0


def test_the_servo_step_is_continuous_increasing_and_full_at_the_limit():
    gap = np.linspace(0.0, P.max_torque * (P.wheel_time_constant + DT), 2001)
    dh = servo_step(gap, P.max_torque, P.wheel_time_constant, DT)
    assert np.all(np.diff(dh) > 0)
    assert np.max(np.abs(np.diff(dh))) < 2 * P.max_torque * DT / 2000  # no jump at the knee
    assert dh[-1] == pytest.approx(P.max_torque * DT, rel=1e-12)
    np.testing.assert_array_equal(servo_step(-gap, P.max_torque, P.wheel_time_constant, DT), -dh)


@pytest.mark.parametrize("mode", ["increment", "momentum"])
@pytest.mark.parametrize("g", [2e-5, -0.003, 0.3, -0.8, 0.97])
def test_a_relabelled_step_moves_the_wheels_as_the_torque_did(mode, g):
    h0 = np.array([0.4, -0.7])
    label = np.array([[g, -0.5 * g]])
    a = relabel(label, h0[None], mode, P, DT)[0]
    assert np.all(np.abs(a) <= 1.0)
    want = _one_step("torque", label[0], h0)
    got = _one_step(mode, a, h0)
    # the servo prescribes dh/dt, the torque mode the motor torque: they differ by the Jw coupling (~Jw / J,
    # 1.4e-4 here; up to 1e-3 where the servo saturates part of the period)
    np.testing.assert_allclose(got, want, rtol=1.5e-3, atol=1e-12)


def test_a_saturated_label_is_full_scale_for_the_whole_period():
    h0 = np.array([0.1, 0.2])
    label = np.array([[1.0, -1.0]])
    inc = relabel(label, h0[None], "increment", P, DT)[0]
    assert inc.tolist() == [1.0, -1.0]
    mom = relabel(label, h0[None], "momentum", P, DT)[0]
    np.testing.assert_allclose(_one_step("momentum", mom, h0), _one_step("torque", label[0], h0), rtol=1.5e-3)


def _collection(folder, mode="torque", steps=5):
    (folder / "episodes").mkdir(parents=True)
    kw = {"action_mode": mode, "control_period": DT, "observation": "precision", "hold_time": 30.0}
    (folder / "collect.json").write_text(json.dumps({"env_id": "UnderactuatedPointing-v0", "episodes": 2,
                                                     "seed": 7, "env_kwargs": kw, "learner": None, "beta": 0.0}))
    rng = np.random.default_rng(0)
    for i in range(2):
        obs = rng.uniform(-0.5, 0.5, (steps, 38)).astype(np.float32)
        label = rng.uniform(-1, 1, (steps, 2)).astype(np.float32)
        np.savez(folder / "episodes" / f"episode_{i:07d}.npz", index=i, obs=obs, label=label, flown=label,
                 success=True, t_f_s=10.0, expert_wall_s=1.0, wall_s=1.0, replans=0)


def test_the_command_writes_a_collection_of_the_new_mode(tmp_path, capsys):
    src, out = tmp_path / "src", tmp_path / "out"
    _collection(src)
    assert main([str(src), "--action-mode", "increment", "--out", str(out)]) == 0
    settings = json.loads((out / "collect.json").read_text())
    assert settings["env_kwargs"]["action_mode"] == "increment" and settings["relabelled_from"] == str(src)
    for i in range(2):
        name = f"episode_{i:07d}.npz"
        with np.load(src / "episodes" / name) as a, np.load(out / "episodes" / name) as b:
            np.testing.assert_array_equal(a["obs"], b["obs"])
            h = a["obs"][:, 12:14].astype(np.float64) * P.max_wheel_momentum
            np.testing.assert_allclose(b["label"], relabel(a["label"], h, "increment", P, DT), rtol=1e-6)
    assert "10 labels in action_mode 'increment'" in capsys.readouterr().out


@pytest.mark.parametrize("case, words", [
    ("momentum collection", ("relabel converts torque labels", "'momentum'")),
    ("same folder", ("--out must differ from DATA",)),
    ("no collection", ("no collect.json",)),
])
def test_bad_inputs_are_named(tmp_path, capsys, case, words):
    src = tmp_path / "src"
    if case != "no collection":
        _collection(src, mode="momentum" if case == "momentum collection" else "torque")
    out = src if case == "same folder" else tmp_path / "out"
    with pytest.raises(SystemExit):
        main([str(src), "--action-mode", "increment", "--out", str(out)])
    err = capsys.readouterr().err
    assert all(w in err for w in words)
    with pytest.raises(ValueError, match="action_mode must be one of"):
        relabel(np.zeros((1, 2)), np.zeros((1, 2)), "torque", P, DT)
