"""The analytic law distilled into a network, by DAgger: ``python -m training.imitation.distill --out DIR``.

The paper's law (:class:`baselines.policies.analytic.AnalyticPolicy`) keeps 100 % on the realistic variant
and beyond it (docs/realism.md), because it reads what a flight computer has (attitude, wheel momenta, the
known |H|) and its answer is a function of the observation alone; a label costs one batched kernel call.
So it is a cheap labeller for DAgger (Ross, Gordon and Bagnell 2011): round 0 lets the law fly
``--episodes`` starts of ``--env`` (behaviour-cloning data); round r >= 1 lets the network fitted on the
data of rounds 0..r-1 fly new starts (the law's action instead on a share ``--beta`` of the steps) while
the law labels every state it visits; each round refits the network on all rounds' data
(:func:`training.imitation.bc.fit`). The agent it writes is a plain PPO ``MlpPolicy`` (the network alone:
no law, no solver at run time), so it loads, compares, exports and fine-tunes like any trained agent.

Every start of round r is ``env.reset(seed=seed + r * episodes + i)``, flown deterministically in the native
vector env (``--n-envs`` copies; a copy that ends is reset with the next start). Output ``DIR``:
``distill.json`` (the settings; a rerun with other settings is refused), ``invocations.json`` (each invocation
that fitted a round: its first round, commit and command; a card lists those up to its round), per round
``round_RR.npz`` (``obs``, ``label``, ``episode``) and ``round_RR.json`` (who flew, success, held time, wall
times), the agent of each round ``agent_RR/`` (fitted on rounds 0..RR), ``check_RR.json`` (the last agent
flown on the next round's starts) and ``agent/`` (the agent that held most on the starts flown after its fit:
agent_RR's are round RR + 1's), then ``summary.json`` and ``report.md``. A rerun resumes after the last
finished round; one with more ``--rounds`` goes on. Seeds overlapping the comparison's held-out starts
(``training.compare --seed 12345``, 1,000 starts) are refused.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ssap_env.files import atomic_write, atomic_write_text
from training.imitation.bc import LOSSES, LR_SCHEDULES, FitOptions, fit, write_agent
from training.imitation.collect import HELD_OUT

__all__ = ["DistillOptions", "fly", "distill", "main"]

DEFAULT_ENV = "UnderactuatedPointingRealistic-v0"
#: the interface of the shipped realistic agents (training/agents/realistic/dr_hold_ppo), with its 60 s hold
DEFAULT_ENV_KWARGS: dict[str, Any] = {"action_mode": "increment", "observation": "precision", "hold_time": 60.0}


@dataclass(frozen=True)
class DistillOptions:
    """What one distillation does (the part of ``distill.json`` a resumed run must match).

    Attributes:
        env_id: registered ssap env id whose keywords the flights start from.
        env_kwargs: keywords on top of the id's (interface, hold).
        rounds: DAgger rounds including round 0, the law's own flights (>= 1).
        episodes: starts per round (>= 1).
        seed: first start's seed (>= 0); round r flies ``seed + r * episodes + i``.
        beta: in rounds >= 1, the probability per step that the law's action is flown, in [0, 1].
        n_envs: vector env copies (>= 1).
        privileged: the law labels with the episode's drawn parameters (inertia, |H|, g_max) in place of
            those the observation shows (the nominal ones under ``parameter_knowledge="nominal"``, where the
            law without them fails: a teacher may know what the student must infer).
        fit: the network's fit, repeated on all data after every round.
    """

    env_id: str = DEFAULT_ENV
    env_kwargs: dict[str, Any] = field(default_factory=lambda: dict(DEFAULT_ENV_KWARGS))
    rounds: int = 6
    episodes: int = 200
    seed: int = 200_000
    beta: float = 0.0
    n_envs: int = 50
    privileged: bool = True
    fit: FitOptions = field(default_factory=FitOptions)

    def __post_init__(self) -> None:
        import ssap_env

        if self.env_id not in ssap_env.ENV_IDS:
            raise ValueError(f"env_id must be one of {', '.join(ssap_env.ENV_IDS)}, got {self.env_id!r}")
        for name in ("rounds", "episodes", "n_envs"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")
        if not (isinstance(self.beta, (int, float)) and 0.0 <= self.beta <= 1.0):
            raise ValueError(f"beta must be in [0, 1], got {self.beta!r}")
        if not isinstance(self.privileged, bool):
            raise ValueError(f"privileged must be True or False, got {self.privileged!r}")
        first, count = HELD_OUT
        last = self.seed + (self.rounds + 1) * self.episodes  # the rounds, then the last agent's check
        if self.seed < first + count and first < last:
            raise ValueError(f"seeds {self.seed}..{last - 1} overlap the "
                             f"comparison's held-out starts {first}..{first + count - 1}: choose another seed")

    @property
    def full_env_kwargs(self) -> dict[str, Any]:
        """The id's keywords, then ``env_kwargs``: what the agent's card records."""
        import ssap_env

        return {**ssap_env.ENV_IDS[self.env_id], **self.env_kwargs}

    def as_json(self) -> dict[str, Any]:
        return {**asdict(self), "fit": {**asdict(self.fit), "net_arch": list(self.fit.net_arch)}}

    def round_seeds(self, r: int) -> list[int]:
        """The seeds of round ``r``'s starts (round ``rounds`` is the last agent's check)."""
        return [self.seed + r * self.episodes + i for i in range(self.episodes)]


def privileged_observations(obs: NDArray[np.float32], parameter_rows: NDArray[np.float64],
                            nominal: Any) -> NDArray[np.float32]:
    """``obs`` (N, n) with its parameter entries (J, |H|, g_max) showing the drawn ``parameter_rows`` (N,
    len(PARAMS)) as ``parameter_knowledge="drawn"`` would, relative to the ``nominal`` SpacecraftParams."""
    from ssap_env.layout import O_GMAX, O_H0, O_J, P_GMAX, P_H0, P_HMAX, P_J

    out = np.array(obs, dtype=np.float32, copy=True)
    out[:, O_J:O_J + 3] = parameter_rows[:, P_J:P_J + 3] / np.asarray(nominal.inertia)
    out[:, O_H0] = parameter_rows[:, P_H0] / parameter_rows[:, P_HMAX]
    out[:, O_GMAX] = parameter_rows[:, P_GMAX] / nominal.max_torque
    return out


def fly(options: DistillOptions, seeds: list[int], learner: Any = None, beta: float = 0.0,
        rng: np.random.Generator | None = None) -> dict[str, Any]:
    """One episode per seed: the law labels every step; the law flies (``learner`` None) or the learner
    does, with the law's action on a share ``beta`` of the steps.

    Returns ``obs`` float32 (T, n), ``label`` float32 (T, 2), ``episode`` int32 (T,) (index into
    ``seeds``), and per episode ``success`` (held: the env's own termination), ``steps``, ``time_s`` and
    ``law_flown_share``.
    """
    from baselines.policies.analytic import AnalyticPolicy
    from ssap_env.vector_env import UnderactuatedPointingVectorEnv

    rng = rng if rng is not None else np.random.default_rng(0)
    n = min(options.n_envs, len(seeds))
    venv = UnderactuatedPointingVectorEnv(n, threads=1, **options.full_env_kwargs)
    law = AnalyticPolicy(venv)
    period = float(venv.scenario.control_period)
    queue = list(range(len(seeds)))
    running = np.array([queue.pop(0) for _ in range(n)])
    obs, _ = venv.reset(seed=[seeds[k] for k in running])
    obs_rows: list[NDArray[np.float32]] = []
    label_rows: list[NDArray[np.float32]] = []
    episode_rows: list[NDArray[np.int32]] = []
    success = np.zeros(len(seeds), dtype=bool)
    steps = np.zeros(len(seeds), dtype=np.int64)
    law_steps = np.zeros(len(seeds), dtype=np.int64)
    active = np.ones(n, dtype=bool)
    nominal = venv.scenario.params
    drawn = venv.parameter_rows  # they change only at a reset
    while active.any():
        label, _ = law.predict(privileged_observations(obs, drawn, nominal) if options.privileged else obs)
        act = np.flatnonzero(active)
        obs_rows.append(obs[act].copy())
        label_rows.append(label[act])
        episode_rows.append(running[act].astype(np.int32))
        if learner is None:
            flown, by_law = label, np.ones(n, dtype=bool)
        else:
            flown = np.asarray(learner.predict(obs)[0], dtype=np.float32).reshape(n, 2)
            by_law = rng.random(n) < beta
            flown = np.where(by_law[:, None], label, flown)
        obs, _, term, trunc, _ = venv.step(flown)
        steps[running[act]] += 1
        law_steps[running[act]] += by_law[act]
        done = (term | trunc) & active
        success[running[done]] = term[done]
        if done.any():
            nxt: list[int | None] = [None] * n
            for i in np.flatnonzero(done):
                if queue:
                    running[i] = queue.pop(0)
                    nxt[i] = seeds[running[i]]
                else:
                    active[i] = False
            if any(s is not None for s in nxt):
                mask = np.array([s is not None for s in nxt])
                obs, _ = venv.reset(seed=nxt, options={"reset_mask": mask})
                drawn = venv.parameter_rows
    venv.close()
    return {"obs": np.concatenate(obs_rows).astype(np.float32), "label": np.concatenate(label_rows),
            "episode": np.concatenate(episode_rows), "success": success, "steps": steps,
            "time_s": steps * period, "law_flown_share": law_steps / np.maximum(steps, 1)}


def _round_path(out: Path, r: int, suffix: str) -> Path:
    return out / f"round_{r:02d}{suffix}"


def _finished(out: Path, r: int) -> bool:
    """Whether round ``r`` has its record and its agent (a rerun skips it)."""
    return _round_path(out, r, ".json").exists() and (out / f"agent_{r:02d}" / "card.json").exists()


def _load_data(out: Path, rounds: int, episodes: int) -> tuple[NDArray[np.float32], NDArray[np.float32],
                                                                 NDArray[np.int64]]:
    obs, label, ep = [], [], []
    for r in range(rounds):
        with np.load(_round_path(out, r, ".npz")) as d:
            obs.append(d["obs"])
            label.append(d["label"])
            ep.append(d["episode"].astype(np.int64) + r * episodes)  # episodes unique across rounds
    return np.concatenate(obs), np.concatenate(label), np.concatenate(ep)


def distill(options: DistillOptions, out: Path, log: Any = print) -> dict[str, Any]:
    """Run (or resume) the rounds into ``out``; the summary."""
    from training.loading import load_agent
    from training.train import _git_commit

    commit = _git_commit()  # the code this invocation runs (a file edited later does not change it)
    out.mkdir(parents=True, exist_ok=True)
    manifest = out / "distill.json"
    settings = options.as_json()
    if manifest.exists():
        old = json.loads(manifest.read_text())
        # more (or fewer) rounds continue the same distillation; any other change would mix two
        if {**old, "rounds": None} != {**settings, "rounds": None}:
            raise ValueError(f"{out} holds a distillation with other settings ({manifest}); choose another --out")
    atomic_write_text(manifest, json.dumps(settings, indent=1) + "\n")
    # every invocation that fits a round, with its commit: an agent's card lists those up to its round
    log_path = out / "invocations.json"
    invocations: list[dict[str, Any]] = json.loads(log_path.read_text()) if log_path.exists() else []
    first_new = next((r for r in range(options.rounds) if not _finished(out, r)), None)
    command = " ".join(["python -m training.imitation.distill", *sys.argv[1:]])
    if first_new is not None:
        invocations.append({"from_round": first_new, "git_commit": commit[0], "git_dirty": commit[1],
                            "command": command})
        atomic_write_text(log_path, json.dumps(invocations, indent=1) + "\n")
    rounds: list[dict[str, Any]] = []
    for r in range(options.rounds):
        agent_dir = out / f"agent_{r:02d}"
        info_path = _round_path(out, r, ".json")
        if _finished(out, r):
            rounds.append(json.loads(info_path.read_text()))
            continue
        seeds = options.round_seeds(r)
        t0 = time.perf_counter()
        learner = None if r == 0 else load_agent(out / f"agent_{r - 1:02d}")
        flown = fly(options, seeds, learner, options.beta, np.random.default_rng([options.seed, r]))
        fly_s = time.perf_counter() - t0

        def save(tmp: str, d: dict[str, Any] = flown) -> None:
            with open(tmp, "wb") as f:  # an open file: np.savez would append ".npz" to the temporary name
                np.savez_compressed(f, obs=d["obs"], label=d["label"], episode=d["episode"])

        atomic_write(_round_path(out, r, ".npz"), save)
        obs, label, episode = _load_data(out, r + 1, options.episodes)
        t1 = time.perf_counter()
        fitted = fit(obs, label, episode, options.fit)
        fit_s = time.perf_counter() - t1
        held = flown["success"]
        info = {"round": r, "flown_by": "law" if r == 0 else f"agent_{r - 1:02d}", "seeds": [seeds[0], seeds[-1]],
                "episodes": options.episodes, "held": int(held.sum()), "held_share": float(held.mean()),
                "steps": int(flown["steps"].sum()), "data_steps": int(len(obs)),
                "law_flown_share": float(flown["law_flown_share"].mean()),
                "t_held_s_median": float(np.median(flown["time_s"][held])) if held.any() else math.nan,
                "fly_wall_s": fly_s, "fit_wall_s": fit_s, "best_epoch": fitted["best_epoch"],
                "validation_mse": fitted["history"][fitted["best_epoch"] - 1]["validation_mse"]}
        write_agent(agent_dir, fitted, options.full_env_kwargs, options.fit,
                    {"command": command, "distillation": {**settings, "round": r, "rounds_data": r + 1},
                     "invocations": [v for v in invocations if v["from_round"] <= r],
                     "wall_time_s": fly_s + fit_s, "data_steps": int(len(obs)),
                     "git_commit_read": "when this invocation of the distillation started"},
                    env_id=options.env_id, commit=commit)
        atomic_write_text(info_path, json.dumps(info, indent=1) + "\n")
        log(f"round {r}: {info['flown_by']} flew {options.episodes} starts, held {info['held']} "
            f"({100 * info['held_share']:.1f} %), {info['steps']:,} steps ({fly_s:.0f} s); fit on "
            f"{len(obs):,} samples: validation MSE {info['validation_mse']:.3g} ({fit_s:.0f} s)")
        rounds.append(info)
    # the last agent flies the next round's starts too (without a refit), so that every agent has been flown
    # on 200 starts it was not fitted on; the one that held most (the later on a tie) is the distillation's
    check_path = out / f"check_{options.rounds - 1:02d}.json"
    if check_path.exists():
        check = json.loads(check_path.read_text())
    else:
        r = options.rounds
        seeds = options.round_seeds(r)
        t0 = time.perf_counter()
        flown = fly(options, seeds, load_agent(out / f"agent_{r - 1:02d}"), options.beta,
                    np.random.default_rng([options.seed, r]))
        check = {"agent": f"agent_{r - 1:02d}", "seeds": [seeds[0], seeds[-1]], "held": int(flown["success"].sum()),
                 "held_share": float(flown["success"].mean()), "fly_wall_s": time.perf_counter() - t0}
        atomic_write_text(check_path, json.dumps(check, indent=1) + "\n")
    flights = [(f"agent_{x['round'] - 1:02d}", x["held_share"]) for x in rounds[1:]] + [(check["agent"],
                                                                                          check["held_share"])]
    chosen = max(reversed(flights), key=lambda f: f[1])[0]
    final = out / "agent"
    if final.exists():
        shutil.rmtree(final)
    shutil.copytree(out / chosen, final)
    summary = {"settings": settings, "rounds": rounds, "check": check, "agent": str(final), "chosen": chosen,
               "held_share_by_agent": dict(flights),
               "wall_s": sum(x["fly_wall_s"] + x["fit_wall_s"] for x in rounds) + check["fly_wall_s"]}
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=1) + "\n")
    atomic_write_text(out / "report.md", report(summary))
    return summary


def report(summary: dict[str, Any]) -> str:
    """The rounds as a Markdown table (the held share of round r is agent_{r-1}'s, on that round's starts)."""
    from baselines.reporting import markdown_table

    rows = [[str(x["round"]), x["flown_by"], f"{x['seeds'][0]}..{x['seeds'][1]}",
             f"{x['held']} / {x['episodes']} ({100 * x['held_share']:.1f} %)",
             f"{x['t_held_s_median']:.1f}", f"{x['data_steps']:,}", f"{x['validation_mse']:.3g}",
             f"{x['fly_wall_s']:.0f} + {x['fit_wall_s']:.0f}"] for x in summary["rounds"]]
    s, c = summary["settings"], summary["check"]
    return (f"# Distillation of the analytic law: {s['env_id']}\n\n"
            f"Keywords {json.dumps(s['env_kwargs'])}; {s['episodes']} starts per round, beta {s['beta']}; "
            f"network {s['fit']['net_arch']}, {s['fit']['epochs']} epochs, loss {s['fit']['loss']}.\n\n"
            + markdown_table(["round", "flown by", "seeds", "held", "median time of the held (s)",
                              "data (steps)", "validation MSE", "wall fly + fit (s)"], rows)
            + f"\n\n{c['agent']} then flew {c['seeds'][0]}..{c['seeds'][1]}: "
            f"held {c['held']} / {s['episodes']} ({100 * c['held_share']:.1f} %). "
            f"Agent: `{summary['agent']}` = {summary['chosen']} (the one that held most on starts it was not "
            f"fitted on); wall time {summary['wall_s']:.0f} s.\n")


def main(argv: list[str] | None = None) -> int:
    import ssap_env
    from training.config import parse_env_kwargs

    parser = argparse.ArgumentParser(prog="python -m training.imitation.distill", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="distillation folder (resumed when it exists)")
    parser.add_argument("--env", default=DEFAULT_ENV, choices=list(ssap_env.ENV_IDS))
    default_kwargs = " ".join(f"{k}:{v}" for k, v in DEFAULT_ENV_KWARGS.items())
    parser.add_argument("--env-kwargs", nargs="*", default=None, metavar="KEY:VALUE",
                        help=f"keywords on top of the id's (default: {default_kwargs})")
    parser.add_argument("--rounds", type=int, default=DistillOptions.rounds)
    parser.add_argument("--episodes", type=int, default=DistillOptions.episodes, help="starts per round")
    parser.add_argument("--seed", type=int, default=DistillOptions.seed)
    parser.add_argument("--beta", type=float, default=DistillOptions.beta)
    parser.add_argument("--n-envs", type=int, default=DistillOptions.n_envs)
    parser.add_argument("--no-privileged", dest="privileged", action="store_false",
                        help="the law labels from the observation as shown (nominal parameters under "
                             "parameter_knowledge='nominal'), not from the drawn ones")
    parser.add_argument("--epochs", type=int, default=FitOptions.epochs)
    parser.add_argument("--batch-size", type=int, default=FitOptions.batch_size)
    parser.add_argument("--learning-rate", type=float, default=FitOptions.learning_rate)
    parser.add_argument("--net-arch", type=int, nargs="+", default=list(FitOptions.net_arch))
    parser.add_argument("--loss", choices=LOSSES, default=FitOptions.loss)
    parser.add_argument("--lr-schedule", choices=LR_SCHEDULES, default="cosine")
    parser.add_argument("--fit-seed", type=int, default=FitOptions.seed)
    parser.add_argument("--scale-constant-inputs", dest="unit_constant", action="store_false",
                        help="normalize entries the data holds constant by 1 / sqrt(epsilon) as VecNormalize "
                             "does, not by 1 (FitOptions.unit_constant)")
    parser.add_argument("--torch-threads", type=int, default=1)
    args = parser.parse_args(argv)
    import torch

    torch.set_num_threads(args.torch_threads)
    env_kwargs = dict(DEFAULT_ENV_KWARGS) if args.env_kwargs is None else parse_env_kwargs(args.env_kwargs)
    try:
        options = DistillOptions(env_id=args.env, env_kwargs=env_kwargs, rounds=args.rounds, episodes=args.episodes,
                                 seed=args.seed, beta=args.beta, n_envs=args.n_envs,
                                 privileged=args.privileged,
                                 fit=FitOptions(net_arch=tuple(args.net_arch), epochs=args.epochs,
                                                batch_size=args.batch_size, learning_rate=args.learning_rate,
                                                loss=args.loss, seed=args.fit_seed, keep="last",
                                                lr_schedule=args.lr_schedule, unit_constant=args.unit_constant))
        summary = distill(options, args.out)
    except ValueError as e:
        parser.error(str(e))
    print(f"{summary['agent']}: {len(summary['rounds'])} rounds in {summary['wall_s']:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
