"""The local LQR controller of the paper's Section 3.1, as a second classical baseline.

Reduced linear model about a rest attitude (Eq. 15), state x = (e_Psi, w1, w2, w3,
e_h), control the virtual torque u = -dh/dt (Section 2.1)::

    d e_Psi / dt = h_f^T w / H0
    dw/dt        = J^-1 (h_f x w) + J^-1 S u
    d e_h / dt   = -u_i

with e_h = h_1 - h_f1 (the paper's choice) or h_2 - h_f2 (its dual). Erratum: Eq. 15
prints -J^-1 h_f^x; linearizing -w x (J w + h) about w = 0 gives +J^-1 h_f^x w, and
only that sign reproduces the controllability matrix of Eq. 16 (tested, together with
a finite-difference Jacobian of the nonlinear model). Conservation of H makes
e_Theta and e_Phi follow once this state is at the origin.

With e_h1 the controllability matrix loses rank when h_f2 = 0 (Phi_f = +-pi/2, targets
on the feasibility boundary); with e_h2 when h_f1 = 0 (alpha = 0). :func:`lqr_design`
picks the full-rank choice (e_h1 unless |h_f2| < |h_f1|) and solves the continuous
algebraic Riccati equation with ``scipy.linalg.solve_continuous_are``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from baselines.policies.analytic import rest_targets_from_observations, scenario_of
from ssap_env.attitude import euler313_from_dcm
from ssap_env.layout import decode_observation

__all__ = ["LinearModel", "linear_model", "controllability_matrix", "lqr_design", "LQRPolicy"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class LinearModel:
    """x' = A x + B u about a rest attitude; ``wheel`` is 1 (state e_h1) or 2 (e_h2)."""

    a: FloatArray
    b: FloatArray
    wheel: int
    h_f: FloatArray


def linear_model(inertia: Any, h_f: Any, wheel: int = 1) -> LinearModel:
    """Eq. 15 about the rest attitude held by wheel momenta ``h_f`` = (h_f1, h_f2), N m s."""
    if wheel not in (1, 2):
        raise ValueError(f"wheel must be 1 (state e_h1) or 2 (state e_h2), got {wheel!r}")
    j = np.asarray(inertia, dtype=np.float64)
    hf = np.array([h_f[0], h_f[1], 0.0])
    h0 = float(np.linalg.norm(hf))
    if h0 <= 0:
        raise ValueError("h_f must be nonzero: the rest attitude stores H0 > 0 in the wheels")
    hx = np.array([[0.0, -hf[2], hf[1]], [hf[2], 0.0, -hf[0]], [-hf[1], hf[0], 0.0]])
    a = np.zeros((5, 5))
    a[0, 1:4] = hf / h0
    a[1:4, 1:4] = hx / j[:, None]
    b = np.zeros((5, 2))
    b[1, 0] = 1.0 / j[0]
    b[2, 1] = 1.0 / j[1]
    b[4, wheel - 1] = -1.0
    return LinearModel(a=a, b=b, wheel=wheel, h_f=hf[:2])


def controllability_matrix(model: LinearModel) -> FloatArray:
    """[B, AB, A^2 B, A^3 B, A^4 B] (5 x 10), the paper's Eq. 16."""
    blocks = [model.b]
    for _ in range(4):
        blocks.append(model.a @ blocks[-1])
    return np.hstack(blocks)


def lqr_design(inertia: Any, h_f: Any, *, q_diag: Any = None, r_diag: Any = None,
               g_max: float = 0.05) -> tuple[FloatArray, LinearModel]:
    """LQR gain K (u = -K x) for the full-rank state choice; Bryson-rule weights by default.

    Default weights: e_Psi 5 deg, |w_i| 0.2 deg/s, e_h 0.05 N m s, |u_i| g_max.
    """
    hf = np.asarray(h_f, dtype=np.float64)
    wheel = 1 if abs(hf[1]) >= abs(hf[0]) else 2
    model = linear_model(inertia, hf, wheel)
    rank = np.linalg.matrix_rank(controllability_matrix(model))
    if rank < 5:
        raise ValueError(f"linear model not controllable (rank {rank}) at h_f = {hf.tolist()}")
    q = np.diag(q_diag if q_diag is not None else
                1.0 / np.array([np.radians(5.0), *[np.radians(0.2)] * 3, 0.05]) ** 2)
    r = np.diag(r_diag if r_diag is not None else [1.0 / g_max**2] * 2)
    p = scipy.linalg.solve_continuous_are(model.a, model.b, q, r)
    k = np.linalg.solve(r, model.b.T @ p)
    return k, model


class LQRPolicy:
    """The LQR as an env policy (``predict`` like SB3), for ``action_mode="torque"``.

    From the observation it forms x = (e_Psi, w, e_h) relative to the first Eq. 13 rest
    attitude, u = -K x, and commands the motor torque g = -u (the wheel servo is not
    used: the LQR acts on dh/dt directly), clipped to g_max. Gains are designed per
    target at the first call and cached by target. Local by design: see
    ``python -m baselines.montecarlo.paper --lqr`` for its region of attraction.
    """

    def __init__(self, env: Any, *, q_diag: Any = None, r_diag: Any = None) -> None:
        sc = scenario_of(env)
        if sc.action_mode != "torque":
            raise ValueError(f"LQRPolicy needs action_mode='torque', the env has {sc.action_mode!r}")
        self.params = sc.params
        self.scales = sc.observation_scales
        self.observation: str = sc.observation  # the env's observation layout
        self.q_diag, self.r_diag = q_diag, r_diag
        self._gains: dict[tuple[float, float], tuple[FloatArray, LinearModel]] = {}

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[NDArray[np.float32], None]:
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        obs2 = obs[None] if single else obs
        targets = rest_targets_from_observations(obs2, self.observation)[:, 0]
        p = self.params
        o = decode_observation(obs2, self.scales, self.observation)
        h0 = o.residual_momentum
        h_f = h0[:, None] * np.stack([np.sin(targets[:, 1]), np.cos(targets[:, 1])], axis=-1)
        psi = euler313_from_dcm(o.t_bi)[:, 0]
        e_psi = (psi - targets[:, 0] + np.pi) % (2 * np.pi) - np.pi
        w = o.rates
        h = o.wheel_momentum
        out = np.empty((len(obs2), 2), dtype=np.float32)
        keys = [(round(float(a), 9), round(float(b), 9)) for a, b in h_f]
        for key in set(keys):
            if key not in self._gains:
                self._gains[key] = lqr_design(p.inertia, key, q_diag=self.q_diag, r_diag=self.r_diag,
                                              g_max=p.max_torque)
            k, model = self._gains[key]
            rows = np.array([kk == key for kk in keys])
            wheel = model.wheel - 1
            x = np.column_stack([e_psi[rows], w[rows], h[rows, wheel] - h_f[rows, wheel]])
            u = -x @ k.T
            out[rows] = np.clip(-u / p.max_torque, -1.0, 1.0)
        return (out[0] if single else out), None
