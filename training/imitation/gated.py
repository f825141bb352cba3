"""Two networks and a gate: ``python -m training.imitation.gated DATA ... --slew AGENT --capture-deg D --out DIR``.

A fitted network learns the slew's bang-bang switches and fails the capture: the expert passes the last
degree in about a second, so the data holds no feedback law between its final pass and its hold, and the
network parks short of the target and drifts out (training/README.md, "Where the capture fails"). Here a
second network is fitted only on the states inside ``D`` deg of the nearer rest attitude whose labels are
the expert's LQR (collections flown with ``--capture-deg`` >= D, whose expert flies its LQR inside that
angle, and the LQR-held part of ``--perturb-phase capture`` collections), with its own input statistics.
The gate reads the angle from the precision observation's error vector: the capture network inside D,
the slew network outside. Per step: the angle and one network call; no solver, no law.

``DIR`` is one self-contained agent: ``DIR/capture`` (the capture network, a PPO agent folder as
``training.imitation.bc`` writes), ``DIR/slew`` (a copy of ``--slew``) and ``DIR/card.json`` (``"policy":
"gated"``, D, the commit, the data and each stage's time), so ``training.loading.load_agent(DIR)`` returns a
:class:`GatedAgent` that ``training.compare``, ``training.robustness`` and ``training.export`` take like any
agent. ``--validate N`` flies the pair on the validation starts; ``--held-out N`` on the comparison's first N
starts (seed 12345, the paper's criterion held 60 s, 1500 s, t_f / t_opt at the first entry against the
shipped minimum-time bound).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shlex
import shutil
import sys
import time
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ssap_env.files import atomic_write_text
from training.imitation.bc import LR_SCHEDULES, FitOptions, capture_angle_rad, fit, write_agent
from training.imitation.collect import ENV_ID

__all__ = ["POLICY", "LEARNER_RECORD", "capture_rows", "gate_angle_rad", "GatedAgent", "load_gated", "held_out",
           "pipeline", "learner_record", "main"]

#: a DAgger collection's record of the agent that flew it (its command, time, commit and pipeline), in its folder
LEARNER_RECORD = "learner.json"
#: ``card.json``'s ``policy`` entry of a gated agent folder
POLICY = "gated"
#: the shipped minimum-time bound of the comparison's first 200 starts (seed 12345)
BOUND = Path(__file__).resolve().parents[2] / "baselines" / "optimal" / "data" / "optimal_s12345_n200.json"


#: what the capture network learns inside D: the expert's LQR only, or also the expert's own flight (its plan's
#: last seconds, then its LQR from the plan's end on)
CAPTURE_LABELS = ("lqr", "expert")


def capture_rows(folders: list[Path], capture_deg: float, labels: str = "lqr",
                 approach_deg: float = 0.0) -> dict[str, Any]:
    """The rows of ``folders`` inside ``capture_deg`` whose labels are the expert's LQR: ``obs``, ``label``,
    ``episode_of``. A collection qualifies if its expert flew with ``capture_deg`` >= this one (every row inside
    is the LQR's) or pushed in the capture phase (its rows from the first push on). With ``labels="expert"``
    any other collection the expert flew qualifies too, pushed everywhere or not (every row inside, with the
    expert's label: its plan, its re-plan after a push, or its LQR), and a learner's flight labelled in a band
    (``collect --label-band``: the expert's minimum-time answers from the learner's states). ``approach_deg`` > 0:
    a banded collection's rows only up to the first of them inside that angle (the learner's approach; where it
    then holds, the expert's minimum-time answers are bang-bang kicks). A band records only the steps inside it,
    so the angle must lie inside the band to cut anything; 0: every row."""
    if labels not in CAPTURE_LABELS:
        raise ValueError(f"labels must be one of {list(CAPTURE_LABELS)}, got {labels!r}")
    if not (math.isfinite(approach_deg) and 0 <= approach_deg < capture_deg):
        raise ValueError(f"approach_deg must be 0 (every row) or an angle in (0, capture_deg = {capture_deg:g}) deg, "
                         f"got {approach_deg!r}")
    obs, label, episode_of = [], [], []
    k = 0
    for folder in folders:
        manifest = Path(folder) / "collect.json"
        if not manifest.is_file():
            raise FileNotFoundError(f"{folder}: no collect.json (not a python -m training.imitation.collect folder)")
        s = json.loads(manifest.read_text())
        own = s.get("capture_deg")
        flown_lqr = s.get("learner") is None and own is not None and own >= capture_deg
        pushed = s.get("learner") is None and s.get("perturb_every", 0) > 0 and s.get("perturb_phase") == "capture"
        # the expert's own flight, pushed or not, except the capture pushes (their LQR part is taken as above);
        # or a learner's flight labelled in a band with the expert's minimum-time answers (collect --label-band)
        banded = s.get("learner") is not None and s.get("label_band_deg") is not None
        plain = labels == "expert" and (s.get("learner") is None and not pushed or banded)
        flown_lqr = flown_lqr or plain  # every row inside D, with the label the expert flew
        if not (flown_lqr or pushed):
            raise ValueError(f"{folder}: its labels inside {capture_deg:g} deg are not the LQR's (collect with "
                             f"--capture-deg >= {capture_deg:g}, or --perturb-every K --perturb-phase capture"
                             + (", or use --capture-labels expert for the expert's own flight)" if labels == "lqr"
                                else "; a DAgger collection without --label-band or pushes outside the capture do "
                                     "not qualify)"))
        for path in sorted((Path(folder) / "episodes").glob("episode_*.npz")):
            with np.load(path) as z:
                o, lab, flown = z["obs"], z["label"], z["flown"]
            angle = capture_angle_rad(o)
            keep = angle < math.radians(capture_deg)
            if banded and approach_deg > 0:  # the approach only: up to the first state inside approach_deg
                inside = np.flatnonzero(angle < math.radians(approach_deg))
                keep &= np.arange(len(o)) <= (inside[0] if len(inside) else len(o))
            if not flown_lqr:  # the pushes start once the LQR holds: the rows before are the tracking expert's
                first = np.flatnonzero(np.any(flown != lab, axis=1))
                keep &= np.arange(len(o)) >= (first[0] if len(first) else len(o))
            obs.append(o[keep])
            label.append(lab[keep])
            episode_of.append(np.full(int(keep.sum()), k))
            k += 1
    if not obs or not sum(len(o) for o in obs):
        raise ValueError(f"no rows inside {capture_deg:g} deg in {[str(f) for f in folders]}")
    return {"obs": np.concatenate(obs), "label": np.concatenate(label), "episode_of": np.concatenate(episode_of)}


def gate_angle_rad(row: NDArray[np.float32]) -> float:
    """The gate's angle for one precision observation (n_obs,), rad: :func:`capture_angle_rad` in Python's
    ``math`` (about a microsecond, where NumPy's ufuncs cost several at batch 1)."""
    from ssap_env.layout import O_EVEC, PRECISION_ANGLE_FLOOR

    log_ratio = math.log1p(math.pi / PRECISION_ANGLE_FLOOR)
    a, b, c = (PRECISION_ANGLE_FLOOR * math.expm1(abs(v) * log_ratio) for v in row[O_EVEC:O_EVEC + 3].tolist())
    return math.sqrt(a * a + b * b + c * c)


class GatedAgent:
    """The capture agent inside ``capture_deg`` of the nearer rest attitude, the slew agent outside, behind the
    interface of :class:`training.loading.Agent` (``predict``, ``make_env``, ``card``, ``env_id``,
    ``env_kwargs``, ``folder``). Both parts are pure networks; the pair keeps no state."""

    def __init__(self, slew: Any, capture: Any, capture_deg: float, card: dict[str, Any] | None = None,
                 folder: Path | None = None) -> None:
        if not (math.isfinite(capture_deg) and 0 < capture_deg <= 180):
            raise ValueError(f"capture_deg must be an angle in (0, 180] deg, got {capture_deg!r}")
        self.slew, self.capture, self.capture_deg = slew, capture, float(capture_deg)
        self.capture_rad = math.radians(capture_deg)
        self.card: dict[str, Any] = card if card is not None else {
            "policy": POLICY, "env_id": getattr(slew, "env_id", None), "env_kwargs": getattr(slew, "env_kwargs", {}),
            "capture_deg": capture_deg}
        self.env_id: str = self.card.get("env_id") or "UnderactuatedPointing-v0"
        self.env_kwargs: dict[str, Any] = dict(self.card.get("env_kwargs") or {})
        self.folder = folder

    def inside(self, obs: NDArray[np.float32]) -> NDArray[np.bool_]:
        """Per row of precision observations (batch, n_obs): whether the capture network acts."""
        out: NDArray[np.bool_] = capture_angle_rad(obs) < self.capture_rad
        return out

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[NDArray[np.float32], Any]:
        """Actions for a raw observation (n_obs,) or a batch (N, n_obs); ``state`` is passed through."""
        obs = np.asarray(observation, dtype=np.float32)
        rows = obs.reshape(-1, obs.shape[-1])
        inside = self.inside(rows)
        out = np.empty((len(rows), 2), dtype=np.float32)
        for mask, agent in ((inside, self.capture), (~inside, self.slew)):
            if mask.any():
                out[mask] = np.asarray(agent.predict(rows[mask], deterministic=True)[0], dtype=np.float32)
        return (out[0] if obs.ndim == 1 else out), state

    def make_env(self, **overrides: Any) -> Any:
        """The slew network's env (the pair's): ``gym.make`` of its keywords, then ``overrides``."""
        return self.slew.make_env(**overrides)


def load_gated(folder: Path, card: dict[str, Any]) -> GatedAgent:
    """The gated agent in ``folder`` (its ``card.json`` already read as ``card``): ``slew/`` and ``capture/``."""
    from training.loading import load_agent

    parts = []
    for part in ("slew", "capture"):
        where = Path(folder) / str(card.get(part, part))
        if not (where / "card.json").is_file():
            raise FileNotFoundError(f"{folder}: the gated agent's {part} network is missing ({where} has no card.json)")
        parts.append(load_agent(where))
    d = card.get("capture_deg")
    if not isinstance(d, (int, float)) or not (math.isfinite(d) and 0 < d <= 180):
        raise ValueError(f"{Path(folder) / 'card.json'}: capture_deg must be an angle in (0, 180] deg, got {d!r}")
    return GatedAgent(parts[0], parts[1], float(d), card, Path(folder))


def held_out(policy: GatedAgent, env_kwargs: dict[str, Any], episodes: int) -> dict[str, Any]:
    """The comparison's first ``episodes`` starts (seed 12345): first entry into the paper's criterion, the
    criterion then held 60 s (flying on up to 60 s past the 1500 s limit), t_f / t_opt at the first entry."""
    import gymnasium as gym

    import ssap_env  # noqa: F401  (registers the ids)

    bound = json.loads(BOUND.read_text())["starts"]
    if not 1 <= episodes <= len(bound):
        raise ValueError(f"held-out episodes must be in [1, {len(bound)}] (the shipped bound), got {episodes}")
    period = float(env_kwargs["control_period"])
    env = gym.make(ENV_ID, max_episode_steps=int(math.ceil(1560.0 / period - 1e-9)),
                   **{**env_kwargs, "hold_time": 60.0})
    entry, held, ratio = [], [], []
    for i in range(episodes):
        obs, info = env.reset(seed=12345 + i)
        first, done = math.nan, False
        while not done:
            obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
            if math.isnan(first) and info["in_criterion"] and info["time"] <= 1500.0 + 1e-9:
                first = float(info["time"])
            done = bool(terminated or truncated)
        entry.append(first)
        held.append(bool(info["is_success"]))
        ratio.append(first / float(bound[i]["t_criterion_s"]))
    r = np.array(ratio)
    ok = np.isfinite(r)
    return {"episodes": episodes, "first_entry": float(ok.mean()), "held_60s": float(np.mean(held)),
            "t_f_s_median": float(np.nanmedian(entry)) if ok.any() else math.nan,
            "t_f_over_t_opt": {q: float(np.percentile(r[ok], p)) if ok.any() else math.nan
                               for q, p in (("median", 50), ("p90", 90), ("worst", 100))}}


#: the rows a forked fitting worker reads (inherited from the parent, not copied through a pipe)
_ROWS: dict[str, NDArray[Any]] = {}


def _fit_member(options: FitOptions) -> tuple[dict[str, Any], float]:
    """One capture fit on :data:`_ROWS`; the fit and its wall time, s."""
    t0 = time.perf_counter()
    fitted = fit(_ROWS["obs"], _ROWS["label"], _ROWS["episode_of"], options)
    return fitted, time.perf_counter() - t0


def _fit_members(rows: dict[str, NDArray[Any]], members: list[FitOptions], workers: int
                 ) -> list[tuple[dict[str, Any], float]]:
    """The fits of ``members`` (one per seed) on ``rows``, up to ``workers`` at once in forked processes (each fit
    is single-threaded and seeded, so the networks do not depend on ``workers``)."""
    _ROWS.update(rows)
    try:
        if workers <= 1 or len(members) <= 1:
            return [_fit_member(m) for m in members]
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(min(workers, len(members)), mp_context=multiprocessing.get_context("fork")) as pool:
            return list(pool.map(_fit_member, members))
    finally:
        _ROWS.clear()


def main(argv: list[str] | None = None) -> int:
    from training.loading import load_agent

    parser = argparse.ArgumentParser(prog="python -m training.imitation.gated", description=__doc__.splitlines()[0])
    parser.add_argument("data", nargs="+", type=Path, help="collections whose labels inside D are the LQR's")
    parser.add_argument("--slew", type=Path, required=True, help="the agent outside D (training.imitation.bc)")
    parser.add_argument("--capture-deg", type=float, required=True, help="the gate's angle D, deg, in (0, 180]")
    parser.add_argument("--capture-labels", choices=CAPTURE_LABELS, default="lqr",
                        help="lqr: the capture network learns the expert's LQR inside D (collections flown with "
                             "--capture-deg >= D, capture pushes); expert: also the expert's own flight inside D "
                             "(plain expert collections: its plan's last seconds, then its LQR)")
    parser.add_argument("--inner", type=Path, default=None, metavar="AGENT",
                        help="a third network inside --inner-deg: the capture agent becomes a gated pair of the "
                             "fitted network (outside) and a copy of AGENT (inside)")
    parser.add_argument("--inner-deg", type=float, default=None, help="the inner gate's angle, deg, in (0, D)")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--epochs", type=int, default=20)
    parser.add_argument("--net-arch", type=int, nargs="+", default=[256, 256])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--approach-deg", type=float, default=0.0, metavar="DEG",
                        help="a banded DAgger collection's rows only up to the first of them inside DEG (the "
                             "learner's approach, not its hold; DEG inside the band), in [0, D) (default 0: every row)")
    parser.add_argument("--members", type=int, default=1, metavar="N",
                        help="fit the capture network N times (seeds --seed to --seed + N - 1) and average the fits "
                             "into one network (training.imitation.ensemble; default 1)")
    parser.add_argument("--workers", type=int, default=1, metavar="W",
                        help="fit up to W of the --members at once, one process and core each (default 1); the "
                             "networks are the same as fitted one after the other")
    parser.add_argument("--outside-deg", type=float, default=0.0, metavar="DEG",
                        help="with --inner: fit the capture network only on the rows at least DEG from rest, in "
                             "[0, --inner-deg) (it never flies inside --inner-deg; default 0: every row inside D)")
    parser.add_argument("--lr-schedule", choices=LR_SCHEDULES, default=FitOptions.lr_schedule)
    parser.add_argument("--mirror", action="store_true",
                        help="also fit every capture row mirrored through the body's e1-e3 plane (ssap_env.symmetry)")
    parser.add_argument("--validate", type=int, default=0, metavar="N", help="fly the pair on N validation starts")
    parser.add_argument("--held-out", type=int, default=0, metavar="N",
                        help="fly the pair on the comparison's first N starts (<= 200)")
    args = parser.parse_args(argv)
    if not (math.isfinite(args.capture_deg) and 0 < args.capture_deg <= 180):
        parser.error(f"--capture-deg must be an angle in (0, 180] deg, got {args.capture_deg}")
    if not (args.slew / "card.json").is_file():
        parser.error(f"--slew: {args.slew} has no card.json (expected an agent folder)")
    if (args.inner is None) != (args.inner_deg is None):
        parser.error("--inner and --inner-deg go together")
    if args.inner is not None:
        if not (math.isfinite(args.inner_deg) and 0 < args.inner_deg < args.capture_deg):
            parser.error(f"--inner-deg must be an angle in (0, --capture-deg = {args.capture_deg:g}) deg, got "
                         f"{args.inner_deg}")
        if not (args.inner / "card.json").is_file():
            parser.error(f"--inner: {args.inner} has no card.json (expected an agent folder)")
    if args.outside_deg and args.inner is None:
        parser.error("--outside-deg goes with --inner (without it the capture network flies to the target)")
    if args.inner is not None and not (math.isfinite(args.outside_deg) and 0 <= args.outside_deg < args.inner_deg):
        parser.error(f"--outside-deg must be an angle in [0, --inner-deg = {args.inner_deg:g}) deg, got "
                     f"{args.outside_deg}")
    if not 1 <= args.members <= 8:
        parser.error(f"--members must be an integer in [1, 8], got {args.members}")
    cores = os.cpu_count() or 1
    if not 1 <= args.workers <= cores:
        parser.error(f"--workers must be an integer in [1, {cores}] (this machine's cores), got {args.workers}")
    slew_card = json.loads((args.slew / "card.json").read_text())
    try:
        options = FitOptions(net_arch=tuple(args.net_arch), epochs=args.epochs, keep="last", seed=args.seed,
                             outside_deg=args.outside_deg, lr_schedule=args.lr_schedule,
                             mirror=args.mirror)
        rows = capture_rows(list(args.data), args.capture_deg, args.capture_labels, args.approach_deg)
    except (FileNotFoundError, ValueError) as e:
        parser.error(str(e))
    from training.train import _git_commit

    commit = _git_commit()  # read when the work starts: the card names the code the pair was fitted with
    if args.out.resolve() == args.slew.resolve() or args.out.resolve() in args.slew.resolve().parents:
        parser.error(f"--out {args.out} must not hold --slew {args.slew} (the slew network is copied into it)")
    command = " ".join(["python -m training.imitation.gated", *(sys.argv[1:] if argv is None else argv)])
    t0 = time.perf_counter()
    members, folders = [], []
    seeds = [replace(options, seed=args.seed + k) for k in range(args.members)]
    try:  # fits of one data set differ in how they blur the switches: average them
        results = _fit_members(rows, seeds, args.workers)
    except ValueError as e:  # --outside-deg left no row
        parser.error(f"--outside-deg {args.outside_deg:g}: {e}")
    for k, (member, (fitted, took)) in enumerate(zip(seeds, results, strict=True)):
        folders.append(args.out / ("capture" if args.members == 1 else f"capture_member{k}"))
        write_agent(folders[-1], fitted, slew_card["env_kwargs"], member,
                    {"command": command, "wall_time_s": took, "capture_deg": args.capture_deg,
                     "data": [str(d) for d in args.data], "data_steps": int(len(rows["obs"]))}, commit=commit)
        members.append({"seed": member.seed, "wall_time_s": took,
                        "validation_mse": fitted["history"][-1]["validation_mse"]})
    fitted_rows = int(fitted["train_samples"] + fitted["validation_samples"])  # those --outside-deg kept
    if args.members > 1:
        from training.imitation.ensemble import merge_agents

        merge_agents(folders, args.out / "capture")
        merged = json.loads((args.out / "capture" / "card.json").read_text())
        atomic_write_text(args.out / "capture" / "card.json", json.dumps(
            {**merged, "command": command, "wall_time_s": time.perf_counter() - t0, "capture_deg": args.capture_deg},
            indent=1) + "\n")
        for folder in folders:  # the merged network holds them all
            shutil.rmtree(folder)
    fit_s = time.perf_counter() - t0
    for part in ("slew", "inner"):
        if (args.out / part).exists():
            shutil.rmtree(args.out / part)
    shutil.copytree(args.slew, args.out / "slew")
    # what every gated card says: the env its networks fly, the code and command that made it
    base = {"policy": POLICY, "algo": "ppo", "residual": False, "env_id": slew_card.get("env_id", ENV_ID),
            "env_kwargs": slew_card["env_kwargs"], "normalize": True, "git_commit": commit[0], "git_dirty": commit[1],
            "command": command}
    capture_part = "capture"
    if args.inner is not None:  # the fitted network outside --inner-deg, a copy of --inner inside
        shutil.copytree(args.inner, args.out / "inner" / "hold")
        shutil.move(str(args.out / "capture"), str(args.out / "inner" / "fast"))
        atomic_write_text(args.out / "inner" / "card.json", json.dumps(
            {**base, "capture_deg": args.inner_deg, "slew": "fast", "capture": "hold",
             "inner_from": str(args.inner)}, indent=1) + "\n")
        capture_part = "inner"
    mse = [m["validation_mse"] for m in members]
    print(f"{args.out}/capture: {len(rows['obs']):,} rows inside {args.capture_deg:g} deg ({fitted_rows:,} fitted), "
          f"validation MSE {', '.join(f'{v:.3g}' for v in mse)}" + (f" ({len(mse)} members)" if len(mse) > 1 else ""))
    policy = GatedAgent(load_agent(args.out / "slew"), load_agent(args.out / capture_part), args.capture_deg)
    card: dict[str, Any] = {
        **base, "capture_deg": args.capture_deg, "slew": "slew", "capture": capture_part,
        "capture_labels": args.capture_labels, "approach_deg": args.approach_deg, "inner_deg": args.inner_deg,
        "inner_from": None if args.inner is None else inner_record(args.inner),
        "git_commit_read": "when the capture fit started",
        "slew_from": {"folder": str(args.slew), "command": slew_card.get("command"),
                      "git_commit": slew_card.get("git_commit"), "git_dirty": slew_card.get("git_dirty"),
                      "fit_wall_time_s": slew_card.get("wall_time_s"), "data_steps": slew_card.get("data_steps"),
                      "data_episodes": slew_card.get("data_episodes"),
                      # an ensemble slew (training.imitation.ensemble): its members' fits come first
                      "member_stages": (slew_card.get("ensemble") or {}).get("member_stages") or []},
        "capture_fit": {"fit": asdict(options), "rows": int(len(rows["obs"])), "rows_fitted": fitted_rows,
                        "wall_time_s": fit_s, "validation_mse": mse[0],
                        # --members N: each fit's seed, time and validation error (validation_mse: the first's)
                        "members": members},
        "data": {"slew": [data_stage(Path(d["folder"])) for d in slew_card.get("data") or []],
                 "capture": [data_stage(Path(d)) for d in args.data]},
    }
    if args.validate > 0:
        from training.imitation.pipeline import PipelineOptions, _fly

        validation = PipelineOptions(validation_episodes=args.validate)
        period = float(slew_card["env_kwargs"]["control_period"])
        env = policy.make_env(max_episode_steps=int(math.ceil(validation.time_limit_s / period - 1e-9)))
        card["validation"] = _fly(env, lambda o: policy.predict(o)[0], None, validation)
        v = card["validation"]
        print(f"{args.out}: validation on {v['episodes']} starts: {100 * v['success']:.1f} % success, t_f median "
              f"{v['t_f_s_median']:.1f} s, 5 deg {v['t_5deg_s']:.1f} s, 1 deg {v['t_1deg_s']:.1f} s, entry "
              f"{v['t_entry_s']:.1f} s ({100 * v['entered_entry']:.0f} % entered)")
    if args.held_out > 0:
        card["held_out"] = h = held_out(policy, slew_card["env_kwargs"], args.held_out)
        print(f"{args.out}: first {h['episodes']} held-out starts: first entry {100 * h['first_entry']:.1f} %, held "
              f"60 s {100 * h['held_60s']:.1f} %, t_f / t_opt median {h['t_f_over_t_opt']['median']:.2f}, p90 "
              f"{h['t_f_over_t_opt']['p90']:.2f}, worst {h['t_f_over_t_opt']['worst']:.2f}")
    card["wall_time_s"] = time.perf_counter() - t0
    atomic_write_text(args.out / "card.json", json.dumps(card, indent=1) + "\n")
    return 0


def inner_record(folder: Path) -> dict[str, Any]:
    """Where a copied hold network came from: its folder, command, commit, fit time and data (for the card)."""
    card = json.loads((Path(folder) / "card.json").read_text())
    return {"folder": str(folder), "command": card.get("command"), "git_commit": card.get("git_commit"),
            "git_dirty": card.get("git_dirty"), "fit_wall_time_s": card.get("wall_time_s"),
            "data": [data_stage(Path(d)) for d in card.get("data") or [] if isinstance(d, str)]}


def collect_command(settings: dict[str, Any], folder: Path) -> str:
    """The ``training.imitation.collect`` command of a collection's settings (its ``collect.json``)."""
    from training.imitation.collect import DEFAULT_ENV_KWARGS

    d = settings
    words = ["python -m training.imitation.collect", f"--episodes {d['episodes']}", f"--seed {d['seed']}",
             f"--out {folder}"]
    if d.get("learner") is not None:
        words += [f"--learner {d['learner']}", f"--beta {d.get('beta', 0.0):g}",
                  f"--label-every {d.get('label_every', 1)}"]
        if d.get("label_band_deg") is not None:
            words.append(f"--label-band {d['label_band_deg'][0]:g} {d['label_band_deg'][1]:g}")
    if d.get("capture_deg") is not None:
        words.append(f"--capture-deg {d['capture_deg']:g}")
    if d.get("perturb_every"):
        words += [f"--perturb-every {d['perturb_every']}", f"--perturb-std {d['perturb_std']:g}",
                  f"--perturb-phase {d['perturb_phase']}"]
    if d.get("time_limit_s", 300.0) != 300.0:
        words.append(f"--time-limit {d['time_limit_s']:g}")
    kw = d.get("env_kwargs") or {}
    if kw != DEFAULT_ENV_KWARGS:
        words.append("--env-kwargs " + " ".join(f"{k}:{json.dumps(v)}" for k, v in kw.items()
                                                if DEFAULT_ENV_KWARGS.get(k) != v))
    return " ".join(words)


def data_stage(folder: Path) -> dict[str, Any]:
    """What a collection holds and what it cost (its ``summary.json``), for the card."""
    summary = Path(folder) / "summary.json"
    s = json.loads(summary.read_text()) if summary.is_file() else {}
    settings = s.get("settings") or {}
    out = {"folder": str(folder), "command": collect_command(settings, folder) if settings else None,
           "episodes": s.get("episodes"), "steps": s.get("steps"),
           "seed": settings.get("seed"), "capture_deg": settings.get("capture_deg"),
           "perturb_every": settings.get("perturb_every", 0), "wall_time_s": s.get("wall_time_s"),
           "workers": s.get("workers"), "ran": s.get("ran")}
    if settings.get("learner") is not None:
        # a DAgger collection: who flew it and how that agent was made (a stage of the pipeline too)
        out.update(learner=settings["learner"], label_band_deg=settings.get("label_band_deg"),
                   label_every=settings.get("label_every", 1))
        recorded = Path(folder) / LEARNER_RECORD
        learner_card = Path(settings["learner"]) / "card.json"
        if recorded.is_file():  # frozen when the collection flew (or repaired from an earlier card's record)
            out.update({k: v for k, v in json.loads(recorded.read_text()).items() if k.startswith("learner_")})
        elif learner_card.is_file():  # frozen now: the learner's folder may later hold another agent (or be gone)
            out.update(learner_record(json.loads(learner_card.read_text())))
        own = str(out["command"]) if out["command"] else None
        if own and any(own == s.get("command") for s in out.get("learner_pipeline") or []):
            raise ValueError(f"{folder}: its learner folder {settings['learner']} now holds an agent built from this "
                             f"very collection, not the one that flew it; write {recorded} with the learner's "
                             "record (learner_command, learner_wall_time_s, learner_git_commit, learner_pipeline)")
    return out


def learner_record(card: dict[str, Any]) -> dict[str, Any]:
    """What a DAgger collection keeps of the agent that flew it (``card``: that agent's card): its command, wall
    time, commit and every stage that built it."""
    return {"learner_command": card.get("command"), "learner_wall_time_s": card.get("wall_time_s"),
            "learner_git_commit": card.get("git_commit"), "learner_pipeline": _agent_pipeline(card, read_learners=True)}


def _stage(command: Any, wall_time_s: Any, git_commit: Any = None, partial: bool = False) -> dict[str, Any]:
    return {"command": command, "wall_time_s": wall_time_s, "git_commit": git_commit, "partial": partial}


def _same_data_key(command: str) -> tuple[str, str] | None:
    """An expert collection's command without its ``--out`` and ``--workers``, and its ``--out``; None for
    any other stage. Each episode is seeded on its own, so two such commands write the same episodes: a
    rerun on more workers into another folder can stand for the first. DAgger collections (``--learner``)
    are left out, since a learner's folder may have held another agent when the first ran."""
    words = shlex.split(command)
    if "training.imitation.collect" not in words or "--learner" in words or "--out" not in words:
        return None
    out = words[words.index("--out") + 1]
    kept = [w for i, w in enumerate(words)
            if w not in ("--out", "--workers") and (i == 0 or words[i - 1] not in ("--out", "--workers"))]
    return " ".join(kept), out


def _agent_pipeline(card: dict[str, Any], read_learners: bool = False, depth: int = 0) -> list[dict[str, Any]]:
    """:func:`pipeline` of a gated card, or the one stage of another agent's card (its command)."""
    if card.get("policy") == POLICY and card.get("slew_from"):
        return pipeline(card, read_learners=read_learners, depth=depth)
    return [_stage(card.get("command"), card.get("wall_time_s"), card.get("git_commit"))]


def pipeline(card: dict[str, Any], read_learners: bool = False, depth: int = 0) -> list[dict[str, Any]]:
    """Every stage that builds the gated agent of ``card`` from nothing, in an order that runs, each once:
    its command, wall time (s), commit (fits) and whether the time is partial (a resumed collection).

    The collections flown by the expert first, then the slew network's DAgger collections (each after its
    learner's own pipeline) and its fit (an ensemble's member fits first, then its merge), the hold network's
    fit, the capture network's DAgger collections, and the card's own command. A DAgger collection's learner
    pipeline is the one :func:`data_stage` froze; cards older than that name only the learner's command.
    Expert collections that differ only in ``--out`` and ``--workers`` (a rerun on more workers that newer
    fits read) run once, the fastest whole run, with symbolic links for the other folders.
    ``read_learners``: where none was frozen, read the learner's card from its folder (at fit time, when the
    folders are the ones the collections flew).
    """
    if depth > 20:
        raise ValueError("the DAgger learners' cards refer to each other in a loop")
    stages: list[dict[str, Any]] = []

    def add(stage: dict[str, Any]) -> None:
        if stage["command"] and stage["command"] not in {s["command"] for s in stages}:
            stages.append(stage)

    def collection(d: dict[str, Any]) -> None:
        if d.get("learner"):
            frozen = d.get("learner_pipeline")
            learner_card = Path(d["learner"]) / "card.json"
            recorded = Path(d["folder"]) / LEARNER_RECORD
            if frozen is None and read_learners and recorded.is_file():
                frozen = json.loads(recorded.read_text()).get("learner_pipeline")
            if frozen is None and read_learners and learner_card.is_file():
                frozen = _agent_pipeline(json.loads(learner_card.read_text()), True, depth + 1)
            if frozen is None:
                frozen = [_stage(d.get("learner_command"), d.get("learner_wall_time_s"), d.get("learner_git_commit"))]
            for s in frozen:
                add(s)
        workers = d.get("workers") or 1
        add(_stage(str(d["command"]) + (f" --workers {workers}" if workers > 1 else ""), d.get("wall_time_s"),
                   partial=(d.get("ran") or 0) < (d.get("episodes") or 0)))

    data = card.get("data") or {}
    inner = card.get("inner_from")
    slew_data, capture_data = data.get("slew") or [], data.get("capture") or []
    for d in [*slew_data, *capture_data, *(inner["data"] if inner else [])]:
        if not d.get("learner"):
            collection(d)
    for d in slew_data:
        if d.get("learner"):
            collection(d)
    slew = card["slew_from"]
    for member in slew.get("member_stages") or []:
        add(_stage(member.get("command"), member.get("wall_time_s"), member.get("git_commit")))
    add(_stage(slew.get("command"), slew.get("fit_wall_time_s"), slew.get("git_commit")))
    if inner:
        add(_stage(inner.get("command"), inner.get("fit_wall_time_s"), inner.get("git_commit")))
    for d in capture_data:
        if d.get("learner"):
            collection(d)
    add(_stage(card.get("command"), card.get("wall_time_s"), card.get("git_commit")))
    return _one_run_per_data(stages)


def _one_run_per_data(stages: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """``stages`` with each group of expert collections that write the same episodes (:func:`_same_data_key`)
    run once: its fastest whole run, where the group's first stood, followed by a symbolic link from each other
    folder of the group to it."""
    folder_of: dict[int, str] = {}  # the expert collections' --out, by stage
    groups: dict[str, list[int]] = {}
    for i, stage in enumerate(stages):
        key = _same_data_key(str(stage["command"]))
        if key is not None:
            folder_of[i] = key[1]
            groups.setdefault(key[0], []).append(i)
    first = {members[0]: members for members in groups.values() if len(members) > 1}
    grouped = {i for members in first.values() for i in members}
    out: list[dict[str, Any]] = []
    for i, stage in enumerate(stages):
        if i not in grouped:
            out.append(stage)
        elif i in first:
            best = min(first[i], key=lambda j: (bool(stages[j]["partial"]), stages[j]["wall_time_s"] is None,
                                                stages[j]["wall_time_s"] or 0.0))
            out.append(stages[best])
            for folder in dict.fromkeys(folder_of[j] for j in first[i]):
                if folder != folder_of[best]:
                    link = os.path.relpath(folder_of[best], os.path.dirname(folder) or ".")
                    out.append(_stage(f"ln -sfn {shlex.quote(link)} {shlex.quote(folder)}", 0.0))
    return out


if __name__ == "__main__":
    sys.exit(main())
