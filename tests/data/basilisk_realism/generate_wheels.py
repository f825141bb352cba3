"""Basilisk reference trajectories for per-wheel friction, with Stribeck (issue 24; README.md here).

Run once with Basilisk installed (``pip install bsk==2.12.1``; Basilisk is imported only here and in
``generate.py``):

    .venv/bin/python tests/data/basilisk_realism/generate_wheels.py

Writes ``w1.csv``, ``w2.csv``, ``w3.csv`` and ``wheels.json`` next to this file. Same set-up as
``generate.py``, whose hub, body torque, row and drive loop it imports (rigid hub with BalancedWheels
about body e1, e2, RK4 at a fixed 1 ms step, the RW effector before the spacecraft in the task, motor
torques zero-order held on the row grid), but each wheel has its own friction, J and Jw differ from
the f cases, and every run lasts 300 s.

* w1: per-wheel Coulomb + viscous friction, no wheel near zero speed.
* w2: per-wheel friction + a constant body torque; both wheels reverse through zero speed
  (the Coulomb switch and the linear band below omegaLimitCycle).
* w3: per-wheel Stribeck friction (betaStatic > 0, fStatic > fCoulomb, a wide omegaLimitCycle):
  the wheels coast to rest, which latches the Stribeck branch, and break away again.

Besides the state, each row records Basilisk's own friction torque and Stribeck latch of each wheel
(``RWConfigPayload.frictionTorque`` / ``frictionStribeck`` after the last integrator stage before
the row), and a recorder of ``rwOutMsgs`` at every 1 ms task step gives the counts in ``wheels.json``
that show the Stribeck branch was on (README.md: how).
"""

from __future__ import annotations

import json
import platform
from pathlib import Path

import numpy as np
from Basilisk import __version__ as bsk_version
from Basilisk.architecture import messaging
from Basilisk.simulation import reactionWheelStateEffector
from Basilisk.utilities import SimulationBaseClass, macros
from generate import add_body_torque, fly, rigid_hub, state_row  # the set-up and the drive loop they share

HERE = Path(__file__).resolve().parent
STEP = 1e-3  # s, Basilisk's fixed RK4 step (the replay uses the same)
DURATION = 300.0
DT_CTRL = 1.0  # s, the command (and row) grid
NO_STRIBECK = {"fStatic": 0.0, "betaStatic": -1.0}
CASES: dict[str, dict[str, object]] = {
    "w1": {"J": [14.0, 11.0, 7.5], "Jw": 2e-3, "q0": [0.9, -0.3, 0.2, 0.25], "w0": [0.02, 0.01, -0.03],
           "h0": [0.4, -0.25], "torque_body": None,
           "wheels": [{"fCoulomb": 8e-4, "cViscous": 1e-6, "omegaLimitCycle": 1e-4, **NO_STRIBECK},
                      {"fCoulomb": 2e-4, "cViscous": 3e-7, "omegaLimitCycle": 1e-4, **NO_STRIBECK}],
           "command": "g1_k = 0.01*sin(0.05*t_k), g2_k = 0.008*cos(0.03*t_k)"},
    "w2": {"J": [6.0, 8.5, 9.5], "Jw": 7e-4, "q0": [0.3, 0.6, -0.5, 0.55], "w0": [-0.01, 0.02, 0.015],
           "h0": [0.05, -0.04], "torque_body": [4e-4, -6e-4, 2.5e-4],
           "wheels": [{"fCoulomb": 6e-4, "cViscous": 2e-6, "omegaLimitCycle": 1e-4, **NO_STRIBECK},
                      {"fCoulomb": 1.5e-4, "cViscous": 4e-7, "omegaLimitCycle": 5e-4, **NO_STRIBECK}],
           "command": "g1_k = 0.004*sin(0.07*t_k), g2_k = -0.003*sin(0.045*t_k + 0.4)"},
    "w3": {"J": [9.0, 12.0, 10.5], "Jw": 1.5e-3, "q0": [0.7, 0.1, 0.7, -0.1], "w0": [0.005, -0.01, 0.008],
           "h0": [7.5e-3, -4.5e-3], "torque_body": None,
           "wheels": [{"fCoulomb": 4e-4, "cViscous": 2e-6, "omegaLimitCycle": 0.05, "fStatic": 1.2e-3,
                       "betaStatic": 0.6},
                      {"fCoulomb": 2.5e-4, "cViscous": 5e-7, "omegaLimitCycle": 0.02, "fStatic": 8e-4,
                       "betaStatic": 1.0}],
           "command": "g1_k = 2e-3 * (0, 1, -1, 0, 1)[floor(t_k / 20) mod 5] (coast, break away, reverse, coast, ...); "
                      "g2_k = 0 for t_k < 30 s, then 1.2e-3 sin(0.05 (t_k - 30))"},
}


def _commands(name: str, n: int) -> np.ndarray:
    t = np.round(np.arange(n) * DT_CTRL, 9)
    if name == "w1":
        return np.stack([0.01 * np.sin(0.05 * t), 0.008 * np.cos(0.03 * t)], axis=1)
    if name == "w2":
        return np.stack([0.004 * np.sin(0.07 * t), -0.003 * np.sin(0.045 * t + 0.4)], axis=1)
    pattern = np.array([0.0, 1.0, -1.0, 0.0, 1.0])
    g1 = 2e-3 * pattern[(np.floor(t / 20.0).astype(int)) % 5]
    g2 = np.where(t < 30.0, 0.0, 1.2e-3 * np.sin(0.05 * (t - 30.0)))
    return np.stack([g1, g2], axis=1)


def run(name: str) -> tuple[np.ndarray, dict[str, object]]:
    case = CASES[name]
    jw = float(case["Jw"])
    sim = SimulationBaseClass.SimBaseClass()
    proc = sim.CreateNewProcess("proc")
    proc.addTask(sim.CreateNewTask("task", macros.sec2nano(STEP)))
    sc, q0 = rigid_hub(case["J"], case["q0"], case["w0"])
    if case["torque_body"] is not None:
        add_body_torque(sim, sc, case["torque_body"])
    rw_eff = reactionWheelStateEffector.ReactionWheelStateEffector()
    rw_eff.ModelTag = "rw"
    wheels = []
    for axis, h, fr in zip(([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]), case["h0"], case["wheels"], strict=True):
        rw = reactionWheelStateEffector.RWConfigPayload()
        rw.gsHat_B = [[v] for v in axis]
        rw.Js = jw
        rw.Omega = h / jw
        rw.RWModel = reactionWheelStateEffector.BalancedWheels
        for key, value in fr.items():
            setattr(rw, key, value)
        rw.rWB_B = [[0.0], [0.0], [0.0]]
        rw_eff.addReactionWheel(rw)
        wheels.append(rw)
    cmd_msg = messaging.ArrayMotorTorqueMsg()
    rw_eff.rwMotorCmdInMsg.subscribeTo(cmd_msg)
    sc.addStateEffector(rw_eff)
    sim.AddModelToTask("task", rw_eff, 200)
    sim.AddModelToTask("task", sc, 100)
    recorders = [rw_eff.rwOutMsgs[i].recorder() for i in range(2)]
    for rec in recorders:
        sim.AddModelToTask("task", rec, 50)
    sim.InitializeSimulation()
    n = round(DURATION / DT_CTRL)
    g = _commands(name, n)
    rows: list[list[float]] = []

    def record(k: int) -> None:
        row = state_row(sc, rw_eff, rows, k * DT_CTRL, jw, g[k] if k < n else np.zeros(2))
        rows.append([*row, wheels[0].frictionTorque, wheels[1].frictionTorque,
                     float(wheels[0].frictionStribeck), float(wheels[1].frictionStribeck)])

    fly(sim, cmd_msg, g, DT_CTRL, record, rows, q0)
    evidence = []
    for rec, fr in zip(recorders, case["wheels"], strict=True):
        # each 1 ms sample: the friction of the previous step's last RK4 stage, and Omega at the sample
        om, f = np.asarray(rec.Omega), np.asarray(rec.frictionTorque)
        coulomb = fr["fCoulomb"] + fr["cViscous"] * np.abs(om)
        # only the Stribeck branch's hump (fStatic - fCoulomb near betaStatic) exceeds the Coulomb law
        above = (np.abs(f) > coulomb + 1e-5) & (np.abs(om) > fr["omegaLimitCycle"])
        evidence.append({"task_steps": int(om.size), "steps_above_coulomb_law": int(above.sum()),
                         "max_friction_over_coulomb_law": float(np.max(np.abs(f) - coulomb)),
                         "min_abs_omega": float(np.min(np.abs(om))),
                         "zero_crossings": int(np.sum(np.sign(om[1:]) * np.sign(om[:-1]) < 0))})
    meta = {"file": f"{name}.csv", "n_rows": n + 1, "dt_ctrl": DT_CTRL, "duration": DURATION, "step": STEP,
            **case, "q0": q0.tolist(), "evidence": evidence}
    return np.array(rows), meta


def main() -> None:
    out: dict[str, object] = {
        "cases": {}, "software": {"bsk": bsk_version, "python": platform.python_version(), "numpy": np.__version__},
        "conventions": "see tests/data/basilisk/README.md (same columns, quaternion scalar first, B rel. N); "
                       "fr1, fr2: Basilisk's frictionTorque (N m) and s1, s2 its frictionStribeck latch, each after "
                       "the last RK4 stage before the row"}
    cases: dict[str, object] = {}
    for name in CASES:
        data, meta = run(name)
        np.savetxt(HERE / str(meta["file"]), data, delimiter=",",
                   header="t,q0,q1,q2,q3,w1,w2,w3,h1,h2,g1,g2,fr1,fr2,s1,s2", comments="", fmt="%.17g")
        cases[name] = meta
        print(name, data.shape, "h end", data[-1, 8:10], "min |Omega|",
              np.abs(data[:, 8:10]).min(axis=0) / float(meta["Jw"]), meta["evidence"])
    out["cases"] = cases
    (HERE / "wheels.json").write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
