"""Basilisk reference trajectories for wheel friction and external torque (issue 11; README.md here).

Run once with Basilisk installed (``pip install bsk==2.12.1``; Basilisk is imported only here):

    .venv/bin/python tests/data/basilisk_realism/generate.py

Writes ``f1.csv``, ``f2.csv``, ``f3.csv`` and ``cases.json`` next to this file. The set-up
follows ``tests/data/basilisk``: a rigid hub (J = the total inertia, BalancedWheels), two
reaction wheels about body e1 and e2, RK4 at 1 ms, motor torques zero-order held on a
0.1 s grid written into a stand-alone ``ArrayMotorTorqueMsg`` before each
``ExecuteSimulation`` to the next grid time.

* f1: wheel friction (Coulomb + viscous, Basilisk's model without Stribeck), no external torque.
* f2: friction + a constant external torque in body axes (``extForceTorque``).
* f3: gravity gradient (``GravityGradientEffector``) in a 500 km circular orbit about a
  point-mass Earth, with friction.
"""

from __future__ import annotations

import json
import math
import platform
from collections.abc import Callable
from pathlib import Path

import numpy as np
from Basilisk import __version__ as bsk_version
from Basilisk.architecture import messaging
from Basilisk.simulation import GravityGradientEffector, extForceTorque, reactionWheelStateEffector, spacecraft
from Basilisk.utilities import RigidBodyKinematics as rbk
from Basilisk.utilities import SimulationBaseClass, macros, simIncludeGravBody

HERE = Path(__file__).resolve().parent
J = [10.0, 9.0, 8.0]
JW = 1e-3
DT_CTRL = 0.1
DURATION = 120.0
STEP_NS = macros.sec2nano(1e-3)
FRICTION = {"fCoulomb": 5e-4, "cViscous": 5e-7}  # N m, N m s/rad
ALTITUDE_KM = 500.0
CASES = {
    "f1": {"q0": [1.0, 0.0, 0.0, 0.0], "w0": [0.01, -0.02, 0.03], "h0": [0.3, -0.2], "torque_body": None,
           "gravity_gradient": False, "command": "g1_k = 0.02*sin(0.3*t_k), g2_k = -0.015*cos(0.2*t_k)"},
    "f2": {"q0": [0.5, 0.5, 0.5, 0.5], "w0": [0.05, 0.04, -0.06], "h0": [-0.5, 0.6],
           "torque_body": [2e-3, -1e-3, 1.5e-3], "gravity_gradient": False,
           "command": "G = numpy.random.default_rng(1).uniform(-0.02, 0.02, size=(n_intervals, 2)); g_k = G[k]"},
    "f3": {"q0": [0.8, 0.2, -0.4, 0.4], "w0": [0.002, -0.001, 0.003], "h0": [0.55, 0.65], "torque_body": None,
           "gravity_gradient": True, "command": "g_k = 0 (free motion under gravity gradient and friction)"},
}


def _commands(name: str, n: int) -> np.ndarray:
    t = np.round(np.arange(n) * DT_CTRL, 9)
    if name == "f1":
        return np.stack([0.02 * np.sin(0.3 * t), -0.015 * np.cos(0.2 * t)], axis=1)
    if name == "f2":
        return np.random.default_rng(1).uniform(-0.02, 0.02, size=(n, 2))
    return np.zeros((n, 2))


def rigid_hub(inertia: list[float], q0: list[float], w0: list[float]) -> tuple[spacecraft.Spacecraft, np.ndarray]:
    """A rigid hub (J = the total inertia) starting at attitude ``q0`` (normalized, returned) and rate ``w0``."""
    sc = spacecraft.Spacecraft()
    sc.hub.mHub = 100.0
    sc.hub.r_BcB_B = [[0.0], [0.0], [0.0]]
    sc.hub.IHubPntBc_B = np.diag(inertia).tolist()
    q = np.array(q0, dtype=float)
    q /= np.linalg.norm(q)
    sc.hub.sigma_BNInit = [[v] for v in rbk.EP2MRP(q)]
    sc.hub.omega_BN_BInit = [[v] for v in w0]
    return sc, q


def add_body_torque(sim: SimulationBaseClass.SimBaseClass, sc: spacecraft.Spacecraft, torque: list[float]) -> None:
    """A constant external torque in body axes (``extForceTorque``)."""
    ext = extForceTorque.ExtForceTorque()
    ext.ModelTag = "ext"
    ext.extTorquePntB_B = [[v] for v in torque]
    sc.addDynamicEffector(ext)
    sim.AddModelToTask("task", ext, 150)


def state_row(sc: spacecraft.Spacecraft, rw_eff: object, rows: list[list[float]], t: float, jw: float,
              g: np.ndarray) -> list[float]:
    """The row (t, q0..q3, w1..w3, h1, h2, g1, g2) of the state now, the quaternion's sign kept continuous."""
    st = sc.scStateOutMsg.read()
    speeds = rw_eff.rwSpeedOutMsg.read().wheelSpeeds  # type: ignore[attr-defined]
    q = rbk.MRP2EP(np.array(st.sigma_BN))
    if rows and float(np.dot(q, rows[-1][1:5])) < 0:
        q = -q  # keep the quaternion's sign continuous (MRP shadow switches)
    return [t, *q, *st.omega_BN_B, jw * speeds[0], jw * speeds[1], *g]


def fly(sim: SimulationBaseClass.SimBaseClass, cmd_msg: messaging.ArrayMotorTorqueMsg, g: np.ndarray,
        dt_ctrl: float, record: Callable[[int], None], rows: list[list[float]], q0: np.ndarray) -> None:
    """Motor torques ``g[k]`` zero-order held on the ``dt_ctrl`` grid, written into ``cmd_msg`` before each
    ``ExecuteSimulation`` to the next grid time; ``record(k)`` at every grid time (row 0 gets ``q0`` as given)."""
    payload = messaging.ArrayMotorTorqueMsgPayload()
    payload.motorTorque = [0.0] * 36
    cmd_msg.write(payload)
    sim.ConfigureStopTime(0)
    sim.ExecuteSimulation()
    record(0)
    rows[0][1:5] = q0.tolist()
    for k in range(len(g)):
        payload = messaging.ArrayMotorTorqueMsgPayload()
        payload.motorTorque = [float(g[k, 0]), float(g[k, 1])] + [0.0] * 34
        cmd_msg.write(payload)
        sim.ConfigureStopTime(macros.sec2nano(round((k + 1) * dt_ctrl, 9)))
        sim.ExecuteSimulation()
        record(k + 1)


def run(name: str) -> tuple[np.ndarray, dict[str, object]]:
    case = CASES[name]
    sim = SimulationBaseClass.SimBaseClass()
    proc = sim.CreateNewProcess("proc")
    proc.addTask(sim.CreateNewTask("task", STEP_NS))
    sc, q0 = rigid_hub(J, case["q0"], case["w0"])
    extra: dict[str, object] = {}
    if case["gravity_gradient"]:
        grav = simIncludeGravBody.gravBodyFactory()
        earth = grav.createEarth()
        earth.isCentralBody = True
        grav.addBodiesTo(sc)
        mu = earth.mu
        radius = 6378.1363e3 + ALTITUDE_KM * 1e3  # Basilisk's REQ_EARTH
        speed = math.sqrt(mu / radius)
        r0 = np.array([radius, 0.0, 0.0])
        v0 = np.array([0.0, speed * math.cos(0.3), speed * math.sin(0.3)])  # orbit plane inclined 0.3 rad
        sc.hub.r_CN_NInit = [[v] for v in r0]
        sc.hub.v_CN_NInit = [[v] for v in v0]
        gg = GravityGradientEffector.GravityGradientEffector()
        gg.ModelTag = "gg"
        gg.addPlanetName(earth.planetName)
        sc.addDynamicEffector(gg)
        sim.AddModelToTask("task", gg, 50)
        extra = {"mu": mu, "orbit_radius": radius, "r0": r0.tolist(), "v0": v0.tolist(),
                 "orbit_rate": math.sqrt(mu / radius**3)}
    if case["torque_body"] is not None:
        add_body_torque(sim, sc, case["torque_body"])
    rw_eff = reactionWheelStateEffector.ReactionWheelStateEffector()
    rw_eff.ModelTag = "rw"
    for axis, h in zip(([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]), case["h0"], strict=True):
        rw = reactionWheelStateEffector.RWConfigPayload()
        rw.gsHat_B = [[v] for v in axis]
        rw.Js = JW
        rw.Omega = h / JW
        rw.RWModel = reactionWheelStateEffector.BalancedWheels
        rw.fCoulomb = FRICTION["fCoulomb"]
        rw.cViscous = FRICTION["cViscous"]
        rw.rWB_B = [[0.0], [0.0], [0.0]]
        rw_eff.addReactionWheel(rw)
    cmd_msg = messaging.ArrayMotorTorqueMsg()
    rw_eff.rwMotorCmdInMsg.subscribeTo(cmd_msg)
    sc.addStateEffector(rw_eff)
    sim.AddModelToTask("task", rw_eff, 200)
    sim.AddModelToTask("task", sc, 100)
    sim.InitializeSimulation()
    n = round(DURATION / DT_CTRL)
    g = _commands(name, n)
    rows: list[list[float]] = []

    def record(k: int) -> None:
        rows.append(state_row(sc, rw_eff, rows, k * DT_CTRL, JW, g[k] if k < n else np.zeros(2)))

    fly(sim, cmd_msg, g, DT_CTRL, record, rows, q0)
    meta = {"file": f"{name}.csv", "n_rows": n + 1, "J": J, "Jw": JW, "dt_ctrl": DT_CTRL, "duration": DURATION,
            **case, "q0": q0.tolist(), "friction": FRICTION, **extra}
    return np.array(rows), meta


def main() -> None:
    out = {"cases": {}, "software": {"bsk": bsk_version, "python": platform.python_version(),
                                     "numpy": np.__version__},
           "conventions": "see tests/data/basilisk/README.md (same columns, quaternion scalar first, B rel. N)"}
    for name in CASES:
        data, meta = run(name)
        np.savetxt(HERE / meta["file"], data, delimiter=",", header="t,q0,q1,q2,q3,w1,w2,w3,h1,h2,g1,g2",
                   comments="", fmt="%.17g")
        out["cases"][name] = meta
        print(name, data.shape, "h end", data[-1, 8:10])
    (HERE / "cases.json").write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
