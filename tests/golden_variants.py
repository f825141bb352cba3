"""Golden rollouts of the variants beside v0: ``UnderactuatedPointingPrecision-v0`` and the realistic variant
(its seeded noise, delays, friction, disturbances), pinned bit for bit like v0's (``golden_cases.py``).

``python tests/golden_variants.py --write`` records them into the file of this machine's CPU class (the reset
path's numpy code picks its SIMD code by CPU, see golden_cases.py). ``golden_variants_avx2.npz`` was recorded on
an AVX2 machine after commit 1646683, and every array equals what commit e2c3ef1 (before the realism package and
the observation codes) computes on the same machine, checked when recording. ``golden_variants_avx512_amd.npz``
is what commit 0194dd2 (the commit that recorded the AVX2 file) computes on the AMD AVX-512 machine of
golden_cases.py, recorded on 2026-12-24: its arrays equal the AVX2 file's, every one. No file yet for the other
AVX-512 class: there the test is skipped with a line saying so. Never rewrite a file to make the test pass: a
difference is a bug.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from golden_cases import _vector_case, cpu_class

import ssap_env  # noqa: F401  (registers the ids)

GOLDEN_VARIANTS = Path(__file__).parent / "data" / f"golden_variants_{cpu_class()}.npz"


def compute() -> dict[str, np.ndarray]:
    """Every golden array of the variants, keyed ``case/field``."""
    cases = {
        "precision": _vector_case("UnderactuatedPointingPrecision-v0", 80, 0.8, 21),
        "realistic": _vector_case("UnderactuatedPointingRealistic-v0", 80, 0.8, 22),
        "realistic_precision_torque": _vector_case("UnderactuatedPointingRealistic-v0", 60, 1.5, 23,
                                                   action_mode="torque", control_period=0.1,
                                                   observation="precision"),
        "realistic_faults": _vector_case("UnderactuatedPointingRealistic-v0", 80, 0.8, 24, realism={
            "fault": "stuck", "fault_window_s": (5.0, 20.0), "fault_duration_s": 10.0, "friction_coulomb_nm": 1e-3,
            "external_torque_inertial_nm": (1e-4, 0.0, 2e-5)}),
    }
    return {f"{c}/{k}": v for c, d in cases.items() for k, v in d.items()}


if __name__ == "__main__":
    arrays = compute()
    if "--write" in sys.argv[1:]:
        np.savez_compressed(GOLDEN_VARIANTS, **arrays)
        print(f"wrote {len(arrays)} arrays to {GOLDEN_VARIANTS}")
    else:
        print(f"{len(arrays)} arrays (pass --write to record them)")
