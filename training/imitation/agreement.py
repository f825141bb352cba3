"""How far a network's actions are from the expert's labels: ``python -m training.imitation.agreement AGENT DATA
... --out DIR``.

DAgger's own measure of a fit: on the states of each collection in ``DATA`` (``training.imitation.collect``
folders; a learner's flight labelled with ``--label-band``, or the expert's own flight) the agent's deterministic
action, clipped to the bounds as the env clips it, against the label, per band of the attitude error to the nearer
rest attitude (``--bands-deg``). Per band: the labelled rows, the mean absolute difference per action entry, and
the share of entries where both are firmly at opposite sides (``|a|, |label| > 0.5``, opposite signs: the network
torques one way where the expert torques the other). On the states of a round the agent was fitted on this is its
training error; on the states it flies itself (a collection whose learner it is) the error DAgger's next round
would correct. ``DIR/summary.json`` and ``DIR/report.md``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ssap_env.files import atomic_write_text

__all__ = ["BANDS_DEG", "FIRM", "agreement", "report", "main"]

#: default band edges of the attitude error, deg
BANDS_DEG = (0.0, 0.15, 3.0, 10.0, 20.0, 40.0, 60.0, 180.0)
#: an action entry this far from zero counts as a firm torque to one side
FIRM = 0.5


def agreement(actions: NDArray[Any], labels: NDArray[Any], angle_deg: NDArray[Any],
              bands_deg: tuple[float, ...] = BANDS_DEG) -> list[dict[str, Any]]:
    """Per band [lo, hi) of ``angle_deg`` (N,): rows, mean |actions - labels| and the share of firmly opposite
    entries over the (N, 2) arrays (``actions`` clipped to [-1, 1] first; NaN where a band holds no row)."""
    a = np.clip(np.asarray(actions, dtype=np.float64), -1.0, 1.0)
    y = np.asarray(labels, dtype=np.float64)
    ang = np.asarray(angle_deg, dtype=np.float64)
    if a.shape != y.shape or a.ndim != 2 or a.shape[1] != 2 or ang.shape != a.shape[:1]:
        raise ValueError(f"actions and labels must be (N, 2) and angle_deg (N,), got {a.shape}, {y.shape}, "
                         f"{ang.shape}")
    out = []
    for lo, hi in zip(bands_deg[:-1], bands_deg[1:], strict=True):
        m = (ang >= lo) & (ang < hi)
        firm = (np.abs(a[m]) > FIRM) & (np.abs(y[m]) > FIRM) & (np.sign(a[m]) != np.sign(y[m]))
        out.append({"band_deg": [lo, hi], "rows": int(m.sum()),
                    "mean_abs_diff": float(np.abs(a[m] - y[m]).mean()) if m.any() else math.nan,
                    "opposite": float(firm.mean()) if m.any() else math.nan})
    return out


def _rows(folder: Path) -> tuple[NDArray[np.float32], NDArray[np.float32], dict[str, Any]]:
    from training.imitation.collect import load_episodes

    manifest = folder / "collect.json"
    if not manifest.is_file():
        raise FileNotFoundError(f"{folder}: no collect.json (not a python -m training.imitation.collect folder)")
    d = load_episodes([folder])
    return d["obs"], d["label"], json.loads(manifest.read_text())


def report(s: dict[str, Any]) -> str:
    lines = [f"# `{s['agent']}` against the expert's labels", "",
             "Per collection and band of the attitude error: labelled rows, mean |action - label| per action "
             f"entry (the action clipped to [-1, 1]), and the share of entries firmly opposite (both beyond "
             f"{FIRM:g}, opposite signs).", "",
             "| collection | flown by (as recorded) | band (deg) | rows | mean abs diff | firmly opposite |",
             "|---|---|---|---|---|---|"]
    for c in s["collections"]:
        for b in c["bands"]:
            if b["rows"]:
                lines.append(f"| `{c['folder']}` | {c['flown_by']} | [{b['band_deg'][0]:g}, {b['band_deg'][1]:g}) | "
                             f"{b['rows']:,} | {b['mean_abs_diff']:.3f} | {100 * b['opposite']:.1f} % |")
    return "\n".join(lines + [""])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m training.imitation.agreement", description=__doc__.splitlines()[0])
    parser.add_argument("agent", help="agent folder or shipped name (its observation layout must be the data's)")
    parser.add_argument("data", nargs="+", type=Path, help="collection folders (training.imitation.collect)")
    parser.add_argument("--bands-deg", type=float, nargs="+", default=list(BANDS_DEG), metavar="EDGE",
                        help="band edges of the attitude error, deg, increasing, in [0, 180]")
    parser.add_argument("--out", type=Path, required=True, help="report folder")
    args = parser.parse_args(argv)
    edges = args.bands_deg
    if (len(edges) < 2 or not all(math.isfinite(e) and 0 <= e <= 180 for e in edges)
            or any(b <= a for a, b in zip(edges[:-1], edges[1:], strict=True))):
        parser.error(f"--bands-deg must be at least two increasing edges in [0, 180] deg, got {edges}")
    from training.imitation.bc import capture_angle_rad
    from training.loading import load_agent

    try:
        agent = load_agent(args.agent)
        data = [(folder, *_rows(folder)) for folder in args.data]
    except (FileNotFoundError, ValueError) as e:
        parser.error(str(e))
    collections = []
    for folder, obs, label, manifest in data:
        try:
            angle = np.degrees(capture_angle_rad(obs))
        except ValueError as e:
            parser.error(f"{folder}: {e}")
        actions = np.asarray(agent.predict(obs, deterministic=True)[0], dtype=np.float64)
        collections.append({"folder": str(folder), "flown_by": manifest.get("learner") or "the expert",
                            "bands": agreement(actions, label, angle, tuple(edges))})
    s = {"agent": args.agent, "bands_deg": edges, "firm": FIRM, "collections": collections,
         "command": "python -m training.imitation.agreement " + " ".join(sys.argv[1:] if argv is None else argv)}
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out / "summary.json", json.dumps(s, indent=1) + "\n")
    text = report(s)
    atomic_write_text(args.out / "report.md", text)
    print(text, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
