"""Behaviour cloning into a PPO agent: ``python -m training.imitation.bc DATA [DATA ...] --out AGENT``.

Fits the actor of an SB3 PPO ``MlpPolicy`` (``net_arch`` hidden layers, tanh, a linear action head)
to the expert's labels in the collections ``DATA`` (:mod:`training.imitation.collect`), by mean
squared error on the action mean, with Adam and a held-out share of the episodes for validation
(the epoch with the lowest validation loss is kept). ``--loss saturation`` suits the expert's
bang-bang labels: the env clips actions to [-1, 1], so on a label at a bound (:data:`SATURATED`) only an
output short of it is penalized (``relu(1 - sign(label) * output) ** 2``), elsewhere the squared error;
``--weight-decay`` is Adam's L2 term. The observation normalization is the data's
mean and variance, stored as the ``VecNormalize`` statistics SB3 agents carry, so the agent folder
(``model.zip``, ``vecnormalize.pkl``, ``card.json``) loads, compares, exports and fine-tunes
(``training.train --algo ppo --init-from AGENT``) like any trained agent. Deterministic given
``--seed`` (one torch thread).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ssap_env.files import atomic_write_text
from training.imitation.collect import ENV_ID, load_episodes

__all__ = ["FitOptions", "fit", "switch_ramp_labels", "teacher_labels", "validate_into_card", "write_agent", "main"]

#: the inner edge of the band ``FitOptions.capture_weight`` weights: the paper's attitude criterion, deg
CAPTURE_INNER_DEG = 0.1
#: VecNormalize's defaults (clip and epsilon), which the saved statistics are used with
CLIP_OBS, EPSILON = 10.0, 1e-8
#: a label at least this far out is at the action bound (the env clips to [-1, 1])
SATURATED = 0.999
LOSSES = ("mse", "saturation", "asinh", "mse+asinh")
LR_SCHEDULES = ("constant", "cosine")



@dataclass(frozen=True)
class FitOptions:
    """Settings of one fit.

    Attributes:
        net_arch: hidden layer widths of the actor (and of the critic PPO builds beside it).
        epochs: passes over the training episodes (>= 1).
        batch_size: samples per gradient step (>= 1).
        learning_rate: Adam's step size (> 0).
        validation: share of the episodes held out for validation, in [0, 1).
        seed: torch and split seed.
        log_std: PPO's state-independent log standard deviation written into the agent (its
            deterministic action is the mean; this matters only to RL fine-tuning).
        loss: "mse" (squared error on the raw output), "saturation" (on a label at a bound, only
            an output short of the bound is penalized; the squared error elsewhere) or "asinh" (squared
            error of ``asinh(a / asinh_scale)``: relative above ``asinh_scale``, so that the hold's
            small torques, a few 1e-5 g_max, weigh about as much as the slew's saturated ones): the
            epoch kept is the one with the lowest validation loss of this kind. "mse+asinh": the squared
            error plus ``asinh_weight`` times the asinh term.
        weight_decay: Adam's L2 penalty (>= 0).
        keep: "best" (the epoch with the lowest validation loss) or "last" (the last epoch).
        asinh_scale: the action scale of ``loss="asinh"`` (> 0).
        asinh_weight: the asinh term's weight in ``loss="mse+asinh"`` (>= 0).
        lr_schedule: "constant" or "cosine" (the step size falls along a half cosine to 0 at the last
            batch, so that the last epoch is not one noisy iterate of Adam at full step).
        unit_constant: an observation entry that the data holds constant (the sensor axis; the nominal J,
            |H| and g_max under ``parameter_knowledge="nominal"``) keeps scale 1 in the normalization instead
            of 1 / sqrt(epsilon) = 1e4, so that a value the data never showed (the drifting true |H| that
            ``parameter_knowledge="drawn"`` shows under an external torque) moves the network by its own
            size, not by 1e4 times it (then clipped to +-10).
        switch_ramp: 0 (the labels as flown), or the cap C >= 1 of the switch-ramp targets
            (:func:`switch_ramp_labels`): a saturated label n steps inside its run of one sign becomes
            sign * min(2 n + 1, C), so that a bang-bang switch is a ramp through zero between two steps
            instead of a jump from one bound to the other; the env's clipping gives back the labels as flown.
        capture_weight: the training loss's weight (> 0; 1: none) of the capture's states, between the paper's
            0.1 deg and ``capture_deg`` from the nearer rest attitude (read from the precision observation's error
            vector), against 1 elsewhere: the expert passes them at speed (3 % of its steps, where 48 % hold inside
            0.1 deg), so that an unweighted loss leaves the network no feedback law there.
        capture_deg: the capture's radius for ``capture_weight``, deg (> 0).
        outside_deg: 0 (every row), or fit only the rows at least this far from the nearer rest attitude, deg
            (> 0): the slew network of a gated agent (:mod:`training.imitation.gated`), which never flies inside
            its gate, then spends none of its width on the capture's and the hold's small torques, and its
            output scale (with ``switch_ramp``) need not suit them. The switch ramps are computed on the whole
            episodes first, so a run's ends are where the expert switched.
        mirror: also fit each row mirrored (:mod:`ssap_env.symmetry`: the plant's reflection through the
            body's e1-e3 plane; observation and label sign-flipped per entry), so that every expert step
            counts twice; a row and its mirror share their episode, so the validation split holds out both.
            The mirror flips the target's elevation over the plane normal to H: with the paper's fixed target
            the mirrored rows are another task (measured: slower, training/README.md).
    """

    net_arch: tuple[int, ...] = (256, 256)
    epochs: int = 30
    batch_size: int = 512
    learning_rate: float = 1e-3
    validation: float = 0.1
    seed: int = 0
    log_std: float = -3.0
    loss: str = "mse"
    weight_decay: float = 0.0
    keep: str = "best"
    asinh_scale: float = 1e-4
    asinh_weight: float = 0.05
    lr_schedule: str = "constant"
    unit_constant: bool = False
    switch_ramp: float = 0.0
    capture_weight: float = 1.0
    capture_deg: float = 2.0
    outside_deg: float = 0.0
    mirror: bool = False

    def __post_init__(self) -> None:
        if not self.net_arch or any(not isinstance(w, int) or w < 1 for w in self.net_arch):
            raise ValueError(f"net_arch must be positive layer widths, got {self.net_arch!r}")
        for name in ("epochs", "batch_size"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {getattr(self, name)!r}")
        if not (math.isfinite(self.learning_rate) and self.learning_rate > 0):
            raise ValueError(f"learning_rate must be > 0, got {self.learning_rate!r}")
        if not 0.0 <= self.validation < 1.0:
            raise ValueError(f"validation must be in [0, 1), got {self.validation!r}")
        if self.loss not in LOSSES:
            raise ValueError(f"loss must be one of {LOSSES}, got {self.loss!r}")
        if not (math.isfinite(self.weight_decay) and self.weight_decay >= 0):
            raise ValueError(f"weight_decay must be >= 0, got {self.weight_decay!r}")
        if self.keep not in ("best", "last"):
            raise ValueError(f"keep must be 'best' or 'last', got {self.keep!r}")
        if not (math.isfinite(self.asinh_scale) and self.asinh_scale > 0):
            raise ValueError(f"asinh_scale must be > 0, got {self.asinh_scale!r}")
        if not (math.isfinite(self.asinh_weight) and self.asinh_weight >= 0):
            raise ValueError(f"asinh_weight must be >= 0, got {self.asinh_weight!r}")
        if not isinstance(self.mirror, bool):
            raise ValueError(f"mirror must be True or False, got {self.mirror!r}")
        if not isinstance(self.unit_constant, bool):
            raise ValueError(f"unit_constant must be True or False, got {self.unit_constant!r}")
        if self.lr_schedule not in LR_SCHEDULES:
            raise ValueError(f"lr_schedule must be one of {LR_SCHEDULES}, got {self.lr_schedule!r}")
        if not (isinstance(self.capture_weight, (int, float)) and not isinstance(self.capture_weight, bool)
                and math.isfinite(self.capture_weight) and self.capture_weight > 0):
            raise ValueError(f"capture_weight must be a finite weight > 0, got {self.capture_weight!r}")
        if not (isinstance(self.capture_deg, (int, float)) and math.isfinite(self.capture_deg)
                and CAPTURE_INNER_DEG < self.capture_deg <= 180):
            raise ValueError(f"capture_deg must be an angle in ({CAPTURE_INNER_DEG}, 180] deg, got "
                             f"{self.capture_deg!r}")
        if not (isinstance(self.switch_ramp, (int, float)) and not isinstance(self.switch_ramp, bool)
                and (self.switch_ramp == 0 or 1 <= self.switch_ramp < math.inf)):
            raise ValueError(f"switch_ramp must be 0 (off) or a finite cap >= 1, got {self.switch_ramp!r}")
        if not (isinstance(self.outside_deg, (int, float)) and not isinstance(self.outside_deg, bool)
                and math.isfinite(self.outside_deg) and 0 <= self.outside_deg < 180):
            raise ValueError(f"outside_deg must be 0 (every row) or an angle in (0, 180) deg, got "
                             f"{self.outside_deg!r}")


def switch_ramp_labels(label: NDArray[np.float32], episode_of: NDArray[np.int64], cap: float) -> NDArray[np.float32]:
    """Targets that are continuous across a bang-bang switch (``FitOptions.switch_ramp``).

    Per episode (rows of one ``episode_of`` value, in time order) and per wheel, each run of consecutive
    labels at the same bound (``abs(label) >= SATURATED``) becomes ``sign * min(2 n + 1, cap)``, n the
    steps to the run's nearer end inside the episode (a run that spans it stays at ``cap``): the steps at
    a run's ends keep +-1, so ``clip(target, -1, 1)`` is the label, and a switch from +1 to -1 reads
    ..., 3, 1, -1, -3, ...: a line through zero at the switch instead of a step. A network fitted to a
    step blurs it on both sides, so it switches early or late by the blur's width; fitted to the line,
    its zero sits where the expert switched. Other labels (the capture's and the hold's small torques)
    are unchanged.
    """
    out = label.astype(np.float32).copy()
    n_rows = len(label)
    cut = np.flatnonzero(np.diff(episode_of)) + 1
    for start, stop in zip(np.r_[0, cut], np.r_[cut, n_rows], strict=True):
        for i in range(label.shape[1]):
            u = label[start:stop, i]
            side = np.where(u >= SATURATED, 1, np.where(u <= -SATURATED, -1, 0))
            edges = np.flatnonzero(np.diff(side)) + 1
            for a, b in zip(np.r_[0, edges], np.r_[edges, len(u)], strict=True):
                if side[a] == 0:
                    continue
                # an episode's first and last steps are not switches: only a run's inner ends count
                k = np.arange(b - a, dtype=np.float64)
                n = np.minimum(k if a > 0 else np.inf, k[::-1] if b < len(u) else np.inf)
                out[start + a:start + b, i] = side[a] * np.minimum(2 * n + 1, cap)
    return out


def capture_angle_rad(obs: NDArray[np.float32]) -> NDArray[np.float64]:
    """Per row of precision observations, the angle to the nearer rest attitude, rad (its error vector, decoded)."""
    from ssap_env.layout import O_EVEC, OBS_PRECISION_SIZE, PRECISION_ANGLE_FLOOR

    if obs.shape[1] != OBS_PRECISION_SIZE:
        raise ValueError(f"capture_weight needs the precision observation ({OBS_PRECISION_SIZE} entries), got "
                         f"{obs.shape[1]}")
    y = obs[:, O_EVEC:O_EVEC + 3].astype(np.float64)
    # inverse of symlog(x; floor, pi): |x| = floor ((1 + pi / floor)^|y| - 1)
    x = PRECISION_ANGLE_FLOOR * np.expm1(np.abs(y) * np.log1p(math.pi / PRECISION_ANGLE_FLOOR))
    out: NDArray[np.float64] = np.linalg.norm(x, axis=1)
    return out


def teacher_labels(teacher: Path, obs: NDArray[np.float32], env_kwargs: dict[str, Any],
                   batch: int = 50_000) -> NDArray[np.float32]:
    """The deterministic actions (clipped to the bounds, as flown) of the agent ``teacher`` on ``obs``."""
    from training.loading import HOLD_KEYWORDS, load_agent

    card = Path(teacher) / "card.json"
    if not card.is_file():
        raise FileNotFoundError(f"{teacher}: no card.json (expected an agent folder)")
    theirs = json.loads(card.read_text()).get("env_kwargs", {})

    def interface(kw: dict[str, Any]) -> dict[str, Any]:
        return {k: v for k, v in kw.items() if k not in HOLD_KEYWORDS}

    if interface(theirs) != interface(env_kwargs):
        raise ValueError(f"{teacher} acts in {theirs}, the collections were flown in {env_kwargs}")
    agent = load_agent(teacher)
    out = [np.asarray(agent.predict(obs[i:i + batch])[0], dtype=np.float32) for i in range(0, len(obs), batch)]
    return np.clip(np.concatenate(out), -1.0, 1.0)


def action_loss(pred: Any, label: Any, loss: str, asinh_scale: float = 1e-4, asinh_weight: float = 0.05) -> Any:
    """Per-element loss of the actor's outputs ``pred`` against ``label`` (torch tensors).

    ``"mse"``: ``(pred - label) ** 2``. ``"saturation"``: where ``abs(label) >= SATURATED``,
    ``relu(1 - sign(label) * pred) ** 2`` (an output past the bound on the label's side is clipped to it
    by the env, so it costs nothing), elsewhere ``(pred - label) ** 2``.
    """
    import torch

    sq = (pred - label) ** 2
    if loss == "mse":
        return sq
    if loss in ("asinh", "mse+asinh"):
        rel = (torch.asinh(pred / asinh_scale) - torch.asinh(label / asinh_scale)) ** 2
        return rel if loss == "asinh" else sq + asinh_weight * rel
    hinge = torch.relu(1.0 - torch.sign(label) * pred) ** 2
    return torch.where(torch.abs(label) >= SATURATED, hinge, sq)


def _actor(n_obs: int, net_arch: tuple[int, ...]) -> Any:
    """The actor as SB3 builds it: ``policy_net`` (Linear, Tanh per layer), then ``action_net``."""
    import torch.nn as nn

    layers: list[nn.Module] = []
    width = n_obs
    for w in net_arch:
        layers += [nn.Linear(width, w), nn.Tanh()]
        width = w
    return nn.ModuleDict({"policy_net": nn.Sequential(*layers), "action_net": nn.Linear(width, 2)})


def fit(obs: NDArray[np.float32], label: NDArray[np.float32], episode_of: NDArray[np.int64],
        options: FitOptions) -> dict[str, Any]:
    """Fit the actor; its state, the normalization statistics and the loss history."""
    import torch

    torch.manual_seed(options.seed)
    torch.set_num_threads(1)
    if options.switch_ramp:
        label = switch_ramp_labels(label, episode_of, options.switch_ramp)
    if options.outside_deg:
        keep = capture_angle_rad(obs) >= math.radians(options.outside_deg)
        if not keep.any():
            raise ValueError(f"outside_deg={options.outside_deg}: no row of the data is that far from rest")
        obs, label, episode_of = obs[keep], label[keep], episode_of[keep]
    if options.mirror:
        from ssap_env.symmetry import mirror_actions, mirror_observations

        obs = np.concatenate([obs, mirror_observations(obs)])
        label = np.concatenate([label, mirror_actions(label)])
        episode_of = np.concatenate([episode_of, episode_of])
    mean = obs.astype(np.float64).mean(axis=0)
    var = obs.astype(np.float64).var(axis=0)
    constant = var <= (1e-6 * np.maximum(np.abs(mean), 1.0)) ** 2
    if options.unit_constant:
        var = np.where(constant, 1.0, var)
    x = np.clip((obs - mean) / np.sqrt(var + EPSILON), -CLIP_OBS, CLIP_OBS).astype(np.float32)
    episodes = np.unique(episode_of)
    rng = np.random.default_rng(options.seed)
    held = rng.choice(episodes, size=int(round(options.validation * len(episodes))), replace=False)
    is_val = np.isin(episode_of, held)
    xt, yt = torch.from_numpy(x[~is_val]), torch.from_numpy(label[~is_val])
    weight = np.ones(len(obs), dtype=np.float32)
    if options.capture_weight != 1.0:
        angle = capture_angle_rad(obs)
        weight[(angle >= math.radians(CAPTURE_INNER_DEG)) & (angle < math.radians(options.capture_deg))] = \
            options.capture_weight
    wt = torch.from_numpy(weight[~is_val])
    xv, yv = torch.from_numpy(x[is_val]), torch.from_numpy(label[is_val])
    actor = _actor(obs.shape[1], options.net_arch)
    opt = torch.optim.Adam(actor.parameters(), lr=options.learning_rate, weight_decay=options.weight_decay)

    def forward(inputs: Any) -> Any:
        return actor["action_net"](actor["policy_net"](inputs))

    history: list[dict[str, float]] = []
    best: tuple[float, dict[str, Any] | None, int] = (math.inf, None, -1)
    gen = torch.Generator().manual_seed(options.seed)
    batches = options.epochs * math.ceil(len(xt) / options.batch_size)
    done = 0
    for epoch in range(options.epochs):
        order = torch.randperm(len(xt), generator=gen)
        total = 0.0
        for k in range(0, len(order), options.batch_size):
            if options.lr_schedule == "cosine":
                for group in opt.param_groups:
                    group["lr"] = 0.5 * options.learning_rate * (1.0 + math.cos(math.pi * done / batches))
            done += 1
            idx = order[k:k + options.batch_size]
            per_step = action_loss(forward(xt[idx]), yt[idx], options.loss, options.asinh_scale,
                                   options.asinh_weight).mean(dim=1)
            loss = torch.sum(wt[idx] * per_step) / torch.sum(wt[idx])
            opt.zero_grad()
            loss.backward()  # type: ignore[no-untyped-call]
            opt.step()
            total += loss.item() * len(idx)
        with torch.no_grad():
            pv = forward(xv)
            val = float(torch.mean((pv - yv) ** 2)) if len(xv) else math.nan
            val_loss = (float(torch.mean(action_loss(pv, yv, options.loss, options.asinh_scale,
                                                     options.asinh_weight))) if len(xv) else math.nan)
            # what the env flies: the output clipped to the bounds
            val_clipped = (float(torch.mean((torch.clamp(pv, -1.0, 1.0) - torch.clamp(yv, -1.0, 1.0)) ** 2))
                           if len(xv) else math.nan)
        history.append({"epoch": epoch + 1, "train_loss": total / max(len(xt), 1), "validation_mse": val,
                        "validation_loss": val_loss, "validation_clipped_mse": val_clipped})
        score = val_loss if len(xv) else history[-1]["train_loss"]
        if score < best[0] or (options.keep == "last" and epoch == options.epochs - 1):
            best = (score, {k: v.detach().clone() for k, v in actor.state_dict().items()}, epoch + 1)
    assert best[1] is not None
    return {"state": best[1], "best_epoch": best[2], "obs_mean": mean, "obs_var": var, "history": history,
            "constant_inputs": [int(i) for i in np.flatnonzero(constant)],
            "train_samples": int((~is_val).sum()), "validation_samples": int(is_val.sum()),
            "validation_episodes": len(held)}


def write_agent(out: Path, fitted: dict[str, Any], env_kwargs: dict[str, Any], options: FitOptions,
                card_extra: dict[str, Any], env_id: str = ENV_ID, commit: tuple[str | None, bool | None] | None = None
                ) -> Path:
    """The agent folder: the fitted actor inside a PPO model, its statistics and its card (``env_id`` with
    ``env_kwargs``: the env it was fitted for; ``commit``: (hash, dirty) read by the caller when its work
    started, else now)."""
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.running_mean_std import RunningMeanStd
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    import ssap_env  # noqa: F401  (registers the ids)

    out.mkdir(parents=True, exist_ok=True)
    venv = DummyVecEnv([lambda: gym.make(env_id, **env_kwargs)])
    norm = VecNormalize(venv, norm_obs=True, norm_reward=False, clip_obs=CLIP_OBS, epsilon=EPSILON)
    rms = norm.obs_rms
    assert isinstance(rms, RunningMeanStd)  # a Box observation: one set of statistics
    rms.mean, rms.var = fitted["obs_mean"].copy(), fitted["obs_var"].copy()
    rms.count = float(fitted["train_samples"] + fitted["validation_samples"])
    policy_kwargs = {"net_arch": {"pi": list(options.net_arch), "vf": list(options.net_arch)},
                     "activation_fn": torch.nn.Tanh, "log_std_init": options.log_std}
    model = PPO("MlpPolicy", norm, policy_kwargs=policy_kwargs, seed=options.seed, device="cpu", verbose=0)
    state = fitted["state"]
    with torch.no_grad():
        model.policy.mlp_extractor.policy_net.load_state_dict(
            {k.split(".", 1)[1]: v for k, v in state.items() if k.startswith("policy_net.")})
        model.policy.action_net.load_state_dict(
            {k.split(".", 1)[1]: v for k, v in state.items() if k.startswith("action_net.")})
    model.save(str(out / "model.zip"))
    norm.save(str(out / "vecnormalize.pkl"))
    from training.train import _git_commit

    commit_hash, dirty = commit if commit is not None else _git_commit()
    card = {"algo": "ppo", "residual": False, "residual_kwargs": None, "env_id": env_id, "env_kwargs": env_kwargs,
            "normalize": True, "git_commit": commit_hash, "git_dirty": dirty,
            "git_commit_read": "when the fit started", "policy_kwargs": {**policy_kwargs, "activation_fn": "tanh"},
            "imitation": {"fit": asdict(options), "best_epoch": fitted["best_epoch"],
                          "constant_inputs": fitted.get("constant_inputs", []),
                          "train_samples": fitted["train_samples"],
                          "validation_samples": fitted["validation_samples"],
                          "validation_episodes": fitted["validation_episodes"], "history": fitted["history"]},
            **card_extra}
    atomic_write_text(out / "card.json", json.dumps(card, indent=1) + "\n")
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m training.imitation.bc", description=__doc__.splitlines()[0])
    parser.add_argument("data", nargs="+", type=Path, help="collection folders (training.imitation.collect)")
    parser.add_argument("--out", type=Path, required=True, help="agent folder to write")
    parser.add_argument("--epochs", type=int, default=FitOptions.epochs)
    parser.add_argument("--batch-size", type=int, default=FitOptions.batch_size)
    parser.add_argument("--learning-rate", type=float, default=FitOptions.learning_rate)
    parser.add_argument("--net-arch", type=int, nargs="+", default=list(FitOptions.net_arch))
    parser.add_argument("--validation", type=float, default=FitOptions.validation)
    parser.add_argument("--seed", type=int, default=FitOptions.seed)
    parser.add_argument("--loss", choices=LOSSES, default=FitOptions.loss)
    parser.add_argument("--weight-decay", type=float, default=FitOptions.weight_decay)
    parser.add_argument("--asinh-scale", type=float, default=FitOptions.asinh_scale)
    parser.add_argument("--asinh-weight", type=float, default=FitOptions.asinh_weight)
    parser.add_argument("--lr-schedule", choices=LR_SCHEDULES, default=FitOptions.lr_schedule)
    parser.add_argument("--switch-ramp", type=float, default=FitOptions.switch_ramp, metavar="CAP",
                        help="0: fit the labels as flown; CAP >= 1: bang-bang runs as ramps through zero at "
                             "each switch, capped at +-CAP (clipped back to the labels by the env)")
    parser.add_argument("--capture-weight", type=float, default=FitOptions.capture_weight, metavar="W",
                        help="loss weight of the states between 0.1 deg and --capture-deg from the rest attitude "
                             "(default 1: none)")
    parser.add_argument("--capture-deg", type=float, default=FitOptions.capture_deg)
    parser.add_argument("--outside-deg", type=float, default=FitOptions.outside_deg, metavar="DEG",
                        help="fit only the rows at least DEG from rest (a gated agent's slew network; default 0: all)")
    parser.add_argument("--mirror", action="store_true",
                        help="also fit every row mirrored through the body's e1-e3 plane (ssap_env.symmetry): "
                             "twice the data from the same expert steps; the mirror of the paper's fixed target "
                             "elevation alpha is -alpha, another task (random targets mirror into their own "
                             "distribution)")
    parser.add_argument("--keep", choices=("best", "last"), default=FitOptions.keep,
                        help="the epoch written: the lowest validation loss, or the last")
    parser.add_argument("--teacher", type=Path, default=None, metavar="AGENT",
                        help="fit the teacher agent's actions on the collections' states instead of the expert's "
                             "labels (distillation, e.g. of a training.imitation.ensemble); same env keywords")
    parser.add_argument("--validate", type=int, default=0, metavar="N",
                        help="then fly the agent on N validation starts (training.imitation.pipeline.validate, "
                             "seeds from --validation-seed) and record success and t_f in its card")
    parser.add_argument("--validation-seed", type=int, default=50_000)
    args = parser.parse_args(argv)
    try:
        options = FitOptions(net_arch=tuple(args.net_arch), epochs=args.epochs, batch_size=args.batch_size,
                             learning_rate=args.learning_rate, validation=args.validation, seed=args.seed,
                             loss=args.loss, weight_decay=args.weight_decay, keep=args.keep,
                             asinh_scale=args.asinh_scale, asinh_weight=args.asinh_weight,
                             lr_schedule=args.lr_schedule, switch_ramp=args.switch_ramp,
                             capture_weight=args.capture_weight, capture_deg=args.capture_deg,
                             outside_deg=args.outside_deg, mirror=args.mirror)
    except ValueError as e:
        parser.error(str(e))
    settings = []
    for folder in args.data:
        manifest = folder / "collect.json"
        if not manifest.exists():
            parser.error(f"{folder}: no collect.json (not a collection of python -m training.imitation.collect)")
        settings.append(json.loads(manifest.read_text()))
    from training.loading import HOLD_KEYWORDS

    # the hold only decides when an episode ends (not what the policy sees or does): collections may differ in it
    kwargs = {json.dumps({k: v for k, v in s["env_kwargs"].items() if k not in HOLD_KEYWORDS}, sort_keys=True)
              for s in settings}
    if len(kwargs) != 1:
        parser.error(f"the collections were flown with different env keywords: {sorted(kwargs)}")
    from training.train import _git_commit

    commit = _git_commit()  # the card's "when the fit started": read before the fit, not when it is written
    t0 = time.perf_counter()
    data = load_episodes(list(args.data))
    if args.teacher is not None:
        try:
            data["label"] = teacher_labels(args.teacher, data["obs"], settings[0]["env_kwargs"])
        except (FileNotFoundError, ValueError) as e:
            parser.error(f"--teacher: {e}")
    episode_of = np.concatenate([np.full(e["steps"], k) for k, e in enumerate(data["episodes"])])
    fitted = fit(data["obs"], data["label"], episode_of, options)
    command = " ".join(["python -m training.imitation.bc", *(sys.argv[1:] if argv is None else argv)])
    extra = {"command": command, "wall_time_s": time.perf_counter() - t0,
             "data": [{"folder": str(f), **{k: s[k] for k in ("seed", "episodes", "learner", "beta")}}
                      for f, s in zip(args.data, settings, strict=True)],
             "data_steps": int(len(data["obs"])), "data_episodes": len(data["episodes"]),
             "teacher": None if args.teacher is None else str(args.teacher)}
    write_agent(args.out, fitted, settings[0]["env_kwargs"], options, extra, commit=commit)
    last = fitted["history"][fitted["best_epoch"] - 1]
    print(f"{args.out}: epoch {fitted['best_epoch']} of {options.epochs}, train {options.loss} "
          f"{last['train_loss']:.4g}, validation {options.loss} {last['validation_loss']:.4g}, validation MSE "
          f"(clipped) {last['validation_clipped_mse']:.4g}, {len(data['obs']):,} samples, "
          f"{extra['wall_time_s']:.0f} s")
    if args.validate > 0:
        validate_into_card(args.out, args.validate, args.validation_seed)
    return 0


def validate_into_card(agent: Path, episodes: int, seed: int) -> dict[str, Any]:
    """Fly ``agent`` on ``episodes`` validation starts from ``seed``, record the figures in its card, print them."""
    from training.imitation.pipeline import PipelineOptions, validate

    v = validate(agent, PipelineOptions(validation_episodes=episodes, validation_seed=seed))
    card = json.loads((agent / "card.json").read_text())
    card["imitation"]["validation"] = {**v, "seed": seed}
    atomic_write_text(agent / "card.json", json.dumps(card, indent=1) + "\n")
    print(f"{agent}: validation on {v['episodes']} starts from seed {seed}: "
          f"{100 * v['success']:.1f} % success, t_f median {v['t_f_s_median']:.1f} s ({v['wall_s']:.0f} s)")
    return v


if __name__ == "__main__":
    sys.exit(main())
