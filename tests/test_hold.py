"""hold_time: success only once the criterion has held for that long; v0 (hold_time=0) unchanged."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import ssap_env  # noqa: F401
from baselines.policies.analytic import AnalyticPolicy
from ssap_env import UnderactuatedPointingEnv, UnderactuatedPointingVectorEnv


def _fly(env, policy, steps):
    obs, info = env.reset(seed=7)
    rows = []
    for _ in range(steps):
        action, _ = policy.predict(obs)
        obs, reward, term, trunc, info = env.step(action)
        rows.append((obs.copy(), reward, term, trunc, info))
        if term or trunc:
            break
    return rows


def test_hold_time_zero_is_v0_bit_for_bit():
    a = UnderactuatedPointingEnv()
    b = UnderactuatedPointingEnv(hold_time=0.0)
    ra, rb = _fly(a, AnalyticPolicy(a), 1000), _fly(b, AnalyticPolicy(b), 1000)
    assert len(ra) == len(rb) and ra[-1][2]  # both end on the first step end inside the criterion
    for (oa, wa, ta, ua, ia), (ob, wb, tb, ub, ib) in zip(ra, rb, strict=True):
        assert oa.tobytes() == ob.tobytes() and wa == wb and ta == tb and ua == ub and ia.keys() == ib.keys()
        assert "held_s" not in ia


def test_success_is_declared_once_the_criterion_has_held():
    env = UnderactuatedPointingEnv(hold_time=30.0)
    rows = _fly(env, AnalyticPolicy(env), 3000)
    *before, last = rows
    assert last[2] and last[4]["is_success"] and last[4]["in_criterion"] and last[4]["held_s"] >= 30.0 - 1e-9
    assert not any(r[2] or r[4]["is_success"] for r in before)
    # the held time counts the current stretch inside the criterion, step by step, and is 0 outside
    period = env.scenario.control_period
    held = np.array([r[4]["held_s"] for r in rows])
    inside = np.array([r[4]["in_criterion"] for r in rows])
    want = np.where(inside, 0.0, 0.0)
    for k in range(1, len(rows)):
        want[k] = want[k - 1] + period if inside[k] and inside[k - 1] else 0.0
    np.testing.assert_allclose(held, want, atol=1e-9)
    crit = np.array([r[4]["attitude_error_deg"] < 0.1 and np.degrees(np.linalg.norm(r[4]["rates"])) < 0.01
                     for r in rows])
    np.testing.assert_array_equal(inside, crit)
    assert held[-1] == pytest.approx(30.0)  # declared at the first step end where 30 s have held


@pytest.mark.parametrize("hold_bonus", ["every", "declared"])
def test_vector_env_holds_like_the_single_env(hold_bonus):
    n = 3
    venv = UnderactuatedPointingVectorEnv(n, hold_time=20.0, hold_bonus=hold_bonus)
    single = [UnderactuatedPointingEnv(hold_time=20.0, hold_bonus=hold_bonus) for _ in range(n)]
    obs, _ = venv.reset(seed=11)
    sobs = [e.reset(seed=11 + i)[0] for i, e in enumerate(single)]
    vpol, spol = AnalyticPolicy(venv), [AnalyticPolicy(e) for e in single]
    done = np.zeros(n, dtype=bool)
    for _ in range(1500):
        actions, _ = vpol.predict(obs)
        obs, reward, term, trunc, info = venv.step(actions)
        for i, e in enumerate(single):
            if done[i]:
                continue
            so, sr, st, su, si = e.step(spol[i].predict(sobs[i])[0])
            sobs[i] = so
            assert so.tobytes() == obs[i].tobytes() and st == term[i] and su == trunc[i] and sr == reward[i]
            assert si["reward_success"] == info["reward_success"][i]
            assert si["held_s"] == info["held_s"][i] and si["in_criterion"] == info["in_criterion"][i]
            assert si["is_success"] == info["is_success"][i]
            done[i] = st or su
        if done.all():
            break
    assert done.all()


def test_declared_bonus_is_paid_once_at_the_held_success():
    every, declared = UnderactuatedPointingEnv(hold_time=30.0), UnderactuatedPointingEnv(hold_time=30.0,
                                                                                          hold_bonus="declared")
    re, rd = _fly(every, AnalyticPolicy(every), 3000), _fly(declared, AnalyticPolicy(declared), 3000)
    assert len(re) == len(rd) and rd[-1][2] and rd[-1][4]["is_success"]
    bonus = every.scenario.success_bonus
    inside = np.array([r[4]["in_criterion"] for r in re])
    assert inside.sum() > 1  # the criterion held over many step ends before the success was declared
    for (oe, we, te, ue, ie), (od, wd, td, ud, idd) in zip(re, rd, strict=True):
        # the same flight (physics, observation, ends, success): only the reward's bonus moves
        assert oe.tobytes() == od.tobytes() and (te, ue) == (td, ud) and ie["is_success"] == idd["is_success"]
        assert ie["in_criterion"] == idd["in_criterion"] and ie["held_s"] == idd["held_s"]
        assert ie["reward_success"] == (bonus if ie["in_criterion"] else 0.0)
        assert idd["reward_success"] == (bonus if idd["is_success"] else 0.0)
        assert wd == pytest.approx(we - ie["reward_success"] + idd["reward_success"], abs=1e-12)
        terms = ("reward_attitude", "reward_rate", "reward_effort", "reward_time", "reward_success", "reward_shaping")
        assert wd == pytest.approx(sum(idd[k] for k in terms), abs=1e-12)
    # the precision variant (shaping on) too; and with hold_time=0 "declared" is v0's first entry, bit for bit
    env = gym.make("UnderactuatedPointingPrecision-v0", hold_time=10.0, hold_bonus="declared")
    obs, _ = env.reset(seed=3)
    env.step(np.zeros(2, dtype=np.float32))
    a, b = UnderactuatedPointingEnv(), UnderactuatedPointingEnv(hold_bonus="declared")
    ra, rb = _fly(a, AnalyticPolicy(a), 1000), _fly(b, AnalyticPolicy(b), 1000)
    assert [(r[0].tobytes(), r[1], r[2], r[3]) for r in ra] == [(r[0].tobytes(), r[1], r[2], r[3]) for r in rb]


@pytest.mark.parametrize("bad", ["once", "", None, 1])
def test_bad_hold_bonus_is_named(bad):
    message = r"hold_bonus must be one of 'every', 'declared', got "
    with pytest.raises(ValueError, match=message):
        UnderactuatedPointingEnv(hold_time=60.0, hold_bonus=bad)
    with pytest.raises(ValueError, match=message):
        gym.make_vec("UnderactuatedPointingPrecision-v0", num_envs=2, vectorization_mode="vector_entry_point",
                     hold_time=60.0, hold_bonus=bad)


@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf"), 1500.0, 2000.0])
def test_bad_hold_time_is_named(bad):
    with pytest.raises(ValueError, match=r"hold_time must be in \[0, time_limit = 1500\) s"):
        UnderactuatedPointingEnv(hold_time=bad)
    with pytest.raises(ValueError, match=r"hold_time must be in \[0, time_limit = 1500\) s"):
        gym.make_vec("UnderactuatedPointing-v0", num_envs=2, vectorization_mode="vector_entry_point", hold_time=bad)
    with pytest.raises(TypeError, match="hold_time must be a real number"):
        UnderactuatedPointingEnv(hold_time="60")


def test_comparison_reports_the_hold(tmp_path):
    import json

    from training import compare

    for hold in (20.0, 0.0):
        out = tmp_path / f"h{hold:g}"
        assert compare.main(["--episodes", "3", "--policies", "analytic", "--agents", "--no-optimal", "--quiet",
                             "--hold-time", str(hold), "--out", str(out)]) == 0
        s = json.loads((out / "summary.json").read_text())["policies"]["analytic"]
        if hold:
            assert s["held"][0] == 1.0 and s["held_of_reached"] == [3, 3, 3]
            worst_att, worst_rate = s["after_entry"]
            assert 0 < worst_att < 0.1 and 0 <= worst_rate < 0.01  # the law stays inside once there
            assert "| held (share of starts) |" in (out / "report.md").read_text()
        else:
            assert "held" not in s
    with pytest.raises(SystemExit):
        compare.main(["--episodes", "1", "--hold-time", "-5", "--out", str(tmp_path / "bad")])
