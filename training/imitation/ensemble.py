"""Fits averaged into one network: ``python -m training.imitation.ensemble AGENT AGENT [...] --out DIR``.

Behaviour-cloning fits of one data set differ by tens of points in how often they hold the criterion
(training/README.md, "Imitation"): each blurs the expert's bang-bang switches and its capture in its own way.
Their average is one network, exactly: the hidden layers side by side (the first layer's rows stacked, the
deeper layers block-diagonal) and the output layer averaging the members' outputs before the env clips them.
The result is a PPO agent like any fit (``training.compare``, ``training.export``, ``training.flight`` take
it), with N times the width and, dense, about N^2 times a member's multiply-adds past the first layer.
The members must share their observation statistics (fits of the same collections do), since the clip of
the normalized observation is not linear and cannot be folded into the first layer.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from ssap_env.files import atomic_write_text

__all__ = ["merge_actors", "merge_agents", "main"]


def merge_actors(states: list[dict[str, Any]]) -> dict[str, Any]:
    """One actor state (``policy_net.K.weight``... ``action_net``, as ``bc._actor``) whose output is the mean of
    the members' outputs: hidden layers side by side, the output layer averaging them."""
    import torch

    if len(states) < 2:
        raise ValueError(f"an ensemble needs at least 2 members, got {len(states)}")
    keys = list(states[0])
    if any(list(s) != keys for s in states):
        raise ValueError("the members' networks differ in their layers: merge fits of one --net-arch depth")
    merged: dict[str, Any] = {}
    layers = sorted({int(k.split(".")[1]) for k in keys if k.startswith("policy_net.")})
    for n, layer in enumerate(layers):
        w = [s[f"policy_net.{layer}.weight"] for s in states]
        merged[f"policy_net.{layer}.weight"] = torch.cat(w) if n == 0 else torch.block_diag(*w)  # type: ignore[no-untyped-call]
        merged[f"policy_net.{layer}.bias"] = torch.cat([s[f"policy_net.{layer}.bias"] for s in states])
    merged["action_net.weight"] = torch.cat([s["action_net.weight"] for s in states], dim=1) / len(states)
    merged["action_net.bias"] = torch.stack([s["action_net.bias"] for s in states]).mean(dim=0)
    return merged


def _actor_state(agent: Any) -> dict[str, Any]:
    policy = agent.model.policy
    state = {f"policy_net.{k}": v.detach().clone() for k, v in policy.mlp_extractor.policy_net.state_dict().items()}
    state.update({f"action_net.{k}": v.detach().clone() for k, v in policy.action_net.state_dict().items()})
    return state


def merge_agents(members: list[Path], out: Path) -> Path:
    """Write the ensemble of the agent folders ``members`` (``training.imitation.bc`` fits) to ``out``."""
    from training.imitation.bc import FitOptions, write_agent
    from training.loading import load_agent

    cards = []
    for m in members:
        path = Path(m) / "card.json"
        if not path.is_file():
            raise FileNotFoundError(f"{m}: no card.json (expected an agent folder written by training.imitation.bc)")
        cards.append(json.loads(path.read_text()))
        if "imitation" not in cards[-1]:
            raise ValueError(f"{m}: not a behaviour-cloning fit (its card has no 'imitation' entry)")
    kwargs = {json.dumps(c["env_kwargs"], sort_keys=True) for c in cards}
    if len(kwargs) != 1 or len({c["env_id"] for c in cards}) != 1:
        raise ValueError(f"the members were fitted for different envs: {sorted(kwargs)}")
    agents = [load_agent(m) for m in members]
    stats = [a.vec_normalize.obs_rms for a in agents]
    for m, s in zip(members[1:], stats[1:], strict=True):
        if not (np.array_equal(s.mean, stats[0].mean) and np.array_equal(s.var, stats[0].var)):
            raise ValueError(f"{m}: its observation statistics differ from {members[0]}'s (fits of other "
                             "collections); an ensemble needs fits of the same collections")
    merged = merge_actors([_actor_state(a) for a in agents])
    arch = tuple(int(merged[f"policy_net.{k}.bias"].shape[0]) for k in
                 sorted({int(k.split(".")[1]) for k in merged if k.startswith("policy_net.")}))
    first = cards[0]["imitation"]
    options = replace(FitOptions(**{**first["fit"], "net_arch": tuple(first["fit"]["net_arch"])}), net_arch=arch)
    fitted = {"state": merged, "obs_mean": np.asarray(stats[0].mean), "obs_var": np.asarray(stats[0].var),
              "best_epoch": first["best_epoch"], "history": [], "constant_inputs": first.get("constant_inputs", []),
              "train_samples": first["train_samples"], "validation_samples": first["validation_samples"],
              "validation_episodes": first["validation_episodes"]}
    commits = {(c.get("git_commit"), c.get("git_dirty")) for c in cards}
    extra = {"ensemble": {"members": [str(m) for m in members],
                          "member_commands": [c.get("command") for c in cards],
                          # each member's own stage (for a pipeline that builds the ensemble from nothing)
                          "member_stages": [{"command": c.get("command"), "wall_time_s": c.get("wall_time_s"),
                                             "git_commit": c.get("git_commit")} for c in cards],
                          "member_validation": [c["imitation"].get("validation") for c in cards],
                          "member_commits": sorted(str(x) for x in commits)},
             "data_steps": cards[0].get("data_steps"), "data_episodes": cards[0].get("data_episodes"),
             "data": cards[0].get("data")}
    commit = next(iter(commits)) if len(commits) == 1 else None
    return write_agent(out, fitted, cards[0]["env_kwargs"], options, extra, env_id=cards[0]["env_id"],
                       commit=commit)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m training.imitation.ensemble", description=__doc__.splitlines()[0])
    parser.add_argument("members", nargs="+", type=Path, help="agent folders written by training.imitation.bc")
    parser.add_argument("--out", type=Path, required=True, help="agent folder to write")
    parser.add_argument("--validate", type=int, default=0, metavar="N",
                        help="then fly it on N validation starts (as training.imitation.bc --validate)")
    parser.add_argument("--validation-seed", type=int, default=50_000)
    args = parser.parse_args(argv)
    if len(args.members) < 2:
        parser.error(f"an ensemble needs at least 2 members, got {len(args.members)}")
    if args.validate < 0:
        parser.error(f"--validate must be an integer >= 0, got {args.validate}")
    t0 = time.perf_counter()
    try:
        merge_agents(args.members, args.out)
    except (FileNotFoundError, ValueError) as e:
        parser.error(str(e))
    card = json.loads((args.out / "card.json").read_text())
    card["command"] = " ".join(["python -m training.imitation.ensemble", *(sys.argv[1:] if argv is None else argv)])
    card["wall_time_s"] = time.perf_counter() - t0
    atomic_write_text(args.out / "card.json", json.dumps(card, indent=1) + "\n")
    print(f"{args.out}: {len(args.members)} members, hidden widths {card['imitation']['fit']['net_arch']}")
    if args.validate > 0:
        from training.imitation.bc import validate_into_card

        validate_into_card(args.out, args.validate, args.validation_seed)
    return 0


if __name__ == "__main__":
    sys.exit(main())
