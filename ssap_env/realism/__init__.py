"""Opt-in imperfections: sensors, actuators, disturbances, faults (docs/realism.md).

* :mod:`.knobs`: :class:`Realism` (every knob, in physical units, off by default), the presets, the mixtures and the
  per-episode row the kernel reads (:data:`REALISM`);
* :mod:`.sensors`: star tracker and gyro measurement models;
* :mod:`.actuators`: wheel friction and the motor's torque-speed limit;
* :mod:`.disturbances`: external torques on the body;
* :mod:`.faults`: torque drop and stuck wheel;
* :mod:`.dynamics`: the realistic integrator that composes them; :mod:`.geometry`: the rest attitudes of the
  drifting H; :mod:`.runtime`: the realistic path of a step, shared by the single and the vector env.
"""

from ssap_env.realism.knobs import (
    ARCSEC,
    EARTH_MU,
    EARTH_RADIUS,
    FAULTS,
    KNOBS,
    KNOWLEDGE,
    MIXTURES,
    N_REALISM,
    PRESETS,
    REALISM,
    REALISTIC,
    REALISTIC_WIDE,
    RPM,
    Realism,
    as_realism,
    as_realism_sets,
)

__all__ = ["Realism", "PRESETS", "REALISTIC", "MIXTURES", "REALISTIC_WIDE", "KNOBS", "FAULTS", "KNOWLEDGE",
           "as_realism", "as_realism_sets", "REALISM", "N_REALISM", "EARTH_MU", "EARTH_RADIUS", "ARCSEC", "RPM"]
