"""The expert's torque labels in another action interface.

``python -m training.imitation.relabel DATA --action-mode M --out DIR``.

The tracking expert flies torque mode (its plans are torques at 0.1 s). For the ablation of the action
interface (issue 23: torque, momentum, increment) its labels are converted step by step into the action
of mode M that moves each wheel's momentum by as much over the same control period dt:

* the torque label g (N m, constant for dt) moves the wheel by dh = g dt (up to the Jw coupling term of
  :func:`ssap_env.dynamics.servo_torque`, ~0.1 % at the defaults);
* a momentum command u is tracked by the servo, dh/dt = (u - h)/tau_h, its motor torque clipped at
  g_max. From a gap d = u - h, the wheel moves by d (1 - exp(-dt/tau_h)) when |d| <= g_max tau_h (the
  servo never saturates), else at g_max until the gap is g_max tau_h, then exponentially
  (:func:`servo_step`). The gap is solved for dh by bisection; a saturated label (|g| >= SATURATED g_max)
  becomes the full-scale action, which keeps the motor at g_max for the whole period;
* ``"momentum"``: a = (h + d) / h_max, clipped to [-1, 1], with h the observation's wheel momentum
  (float32: the hold's steps of ~1e-8 N m s are below its resolution, one of the things the ablation shows);
* ``"increment"``: a = cbrt(d / (g_max (2 tau_h + dt))) (the env's cube, ``increment_linear`` 0).

The observations are unchanged (the states the expert visited). ``DIR`` is a collection like
:mod:`training.imitation.collect`'s, with ``action_mode`` replaced in its env keywords and the source in
``relabelled_from``, so :mod:`training.imitation.bc` fits it and validates the fit in mode M.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ssap_env.files import atomic_write_text
from ssap_env.params import SpacecraftParams
from training.imitation.bc import SATURATED

__all__ = ["MODES", "servo_step", "relabel", "main"]

FloatArray = NDArray[np.float64]
#: the interfaces a torque label converts to
MODES = ("momentum", "increment")


def servo_step(gap: FloatArray, g_max: float, tau_h: float, dt: float) -> FloatArray:
    """How far the servo moves a wheel in dt from a momentum gap ``gap`` = u - h (N m s), its torque <= g_max."""
    d = np.abs(np.asarray(gap, dtype=np.float64))
    knee = g_max * tau_h  # the gap below which the servo's torque d / tau_h is under the limit
    linear = d * -np.expm1(-dt / tau_h)
    t_sat = np.minimum((d - knee) / g_max, dt)  # time at the limit, while the gap closes to the knee
    saturated = g_max * t_sat + np.where(t_sat < dt, knee * -np.expm1(-(dt - t_sat) / tau_h), 0.0)
    return np.copysign(np.where(d <= knee, linear, saturated), gap)


def _gap_for(dh: FloatArray, g_max: float, tau_h: float, dt: float) -> FloatArray:
    """The gap whose :func:`servo_step` is ``dh`` (|dh| < g_max dt), by bisection on the increasing branch."""
    target = np.abs(dh)
    lo, hi = np.zeros_like(target), np.full_like(target, g_max * (tau_h + dt))  # servo_step(hi) = g_max dt
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        below = servo_step(mid, g_max, tau_h, dt) < target
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
    gap: FloatArray = np.copysign(0.5 * (lo + hi), dh)
    return gap


def relabel(label: Any, wheel_momentum: Any, action_mode: str, params: SpacecraftParams, dt: float) -> FloatArray:
    """Actions (T, 2) of ``action_mode`` for torque labels ``label`` (T, 2), in [-1, 1] (g / g_max), at wheel
    momenta ``wheel_momentum`` (T, 2), N m s."""
    if action_mode not in MODES:
        raise ValueError(f"action_mode must be one of {MODES}, got {action_mode!r}")
    g = np.asarray(label, dtype=np.float64)
    h = np.asarray(wheel_momentum, dtype=np.float64)
    if g.ndim != 2 or g.shape[1] != 2 or h.shape != g.shape:
        raise ValueError(f"label and wheel_momentum must both have shape (T, 2), got {g.shape} and {h.shape}")
    g_max, tau_h, h_max = params.max_torque, params.wheel_time_constant, params.max_wheel_momentum
    full = np.abs(g) >= SATURATED
    gap = _gap_for(np.clip(g, -SATURATED, SATURATED) * g_max * dt, g_max, tau_h, dt)
    # a saturated label: a gap of g_max (2 tau_h + dt), which keeps the motor at g_max all period (the
    # increment mode's a = +-1, ssap_env.dynamics.increment_command)
    step = g_max * (2.0 * tau_h + dt)
    gap = np.where(full, np.sign(g) * step, gap)
    if action_mode == "increment":
        return np.cbrt(gap / step)
    return np.clip((h + gap) / h_max, -1.0, 1.0)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m training.imitation.relabel", description=__doc__.splitlines()[0])
    parser.add_argument("data", type=Path, help="a torque-mode collection (training.imitation.collect)")
    parser.add_argument("--action-mode", choices=MODES, required=True, help="the interface to convert to")
    parser.add_argument("--out", type=Path, required=True, help="the relabelled collection to write")
    args = parser.parse_args(argv)
    manifest = args.data / "collect.json"
    if not manifest.exists():
        parser.error(f"{args.data}: no collect.json (not a collection of python -m training.imitation.collect)")
    settings = json.loads(manifest.read_text())
    kw = dict(settings["env_kwargs"])
    if kw.get("action_mode", "momentum") != "torque":
        parser.error(f"{args.data}: its labels are in action_mode {kw.get('action_mode', 'momentum')!r}; "
                     "relabel converts torque labels")
    if args.out.resolve() == args.data.resolve():
        parser.error("--out must differ from DATA (the source labels are kept)")
    from ssap_env.layout import OBSERVATIONS
    from training.imitation.collect import ENV_ID, _write_shard

    if settings.get("env_id", ENV_ID) != ENV_ID or "params" in kw:
        parser.error(f"{args.data}: relabel converts collections of {ENV_ID} with its nominal parameters")
    params = SpacecraftParams()
    dt = float(kw.get("control_period", 0.5))
    layout = OBSERVATIONS[kw.get("observation", "standard")]
    at = layout.at("wheel_momentum")
    paths = sorted((args.data / "episodes").glob("episode_*.npz"))
    if not paths:
        parser.error(f"{args.data}: no episodes/episode_*.npz")
    (args.out / "episodes").mkdir(parents=True, exist_ok=True)
    steps = 0
    for p in paths:
        with np.load(p) as z:
            record = {k: z[k] for k in z.files}
        h = record["obs"][:, at:at + 2].astype(np.float64) * params.max_wheel_momentum
        record["label"] = relabel(record["label"], h, args.action_mode, params, dt).astype(np.float32)
        steps += len(record["label"])
        _write_shard(args.out / "episodes" / p.name, record)
    kw["action_mode"] = args.action_mode
    out_settings = {**settings, "env_kwargs": kw, "relabelled_from": str(args.data),
                    "relabel_command": " ".join(["python -m training.imitation.relabel",
                                                 *(sys.argv[1:] if argv is None else argv)])}
    atomic_write_text(args.out / "collect.json", json.dumps(out_settings, indent=1) + "\n")
    print(f"{args.out}: {len(paths)} episodes, {steps:,} labels in action_mode {args.action_mode!r} "
          f"(from {args.data}, torque at {dt:g} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
