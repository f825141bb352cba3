"""``python -m baselines.optimal.multistart``: how far from global the shipped bound may be (issue 22).

The shipped bound (``baselines/optimal/data/optimal_s12345_n200.json``) is the best local
optimum IPOPT found from the default multistart (per rest attitude: the analytic law's
trajectory, the interpolated guess, two random-waypoint guesses). This study solves the
first ``--starts`` of those starts again with the wide multistart
(:attr:`baselines.optimal.solve.OptimalOptions.wide`: ``--guesses`` guesses per rest
attitude, the default ones drawn exactly as before plus every kind of
:data:`baselines.optimal.solve.WIDE_KINDS`), with the bound file's own discretization and
IPOPT settings, and reports against the file: on how many starts the wide multistart finds
a faster maneuver (t_opt, and t_criterion, the minimum time into the criterion set that the
comparison uses), by how much, which guess kinds win, every solve's status per kind, the
wall time per start, and the criterion-set margin (t_opt - t_criterion) / t_opt.

Each start's record (:func:`baselines.optimal.cli.solve_start`, plus the bound file's times)
is appended to ``DIR/starts.jsonl`` as soon as it is solved, so a rerun with the same
arguments skips the finished starts (``DIR/meta.json`` keeps the settings; another setting
in the same ``DIR`` is refused). ``DIR/summary.json`` and ``DIR/report.md`` are rewritten at
the end of every run.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["main", "summarize", "table", "margins", "best_known", "MEANINGFUL"]

#: relative improvement that counts as meaningful (the issue's 0.1 %), and the solver-noise floor
MEANINGFUL = 1e-3
NOISE = 1e-6
#: solves that are not guesses
_NOT_GUESSES = ("refined", "criterion")
#: the default pipeline's guess kinds
_DEFAULT_KINDS = ("analytic", "interpolated", "random")
#: the bound file's options the study reuses (so its times are comparable)
_SOLVER_FIELDS = ("intervals", "substeps", "refine", "wheel2", "tol", "max_iter", "max_cpu_time", "multistart",
                  "criterion", "criterion_margin")


def _stats(v: list[float]) -> dict[str, float]:
    a = np.asarray([x for x in v if math.isfinite(x)], dtype=np.float64)
    if not len(a):
        return {"n": 0, "median": math.nan, "p90": math.nan, "max": math.nan, "min": math.nan}
    return {"n": int(len(a)), "median": float(np.median(a)), "p90": float(np.percentile(a, 90)),
            "max": float(a.max()), "min": float(a.min())}


def margins(records: list[dict[str, Any]]) -> dict[str, Any]:
    """The criterion-set margin (t_opt - t_criterion) / t_opt over records with both times: stats and the
    number above 0.1 %."""
    m = [(r["t_opt_s"] - r["t_criterion_s"]) / r["t_opt_s"] for r in records
         if math.isfinite(_f(r.get("t_opt_s"))) and math.isfinite(_f(r.get("t_criterion_s")))]
    return {**_stats(m), "above_0.1%": int(sum(x > MEANINGFUL for x in m))}


def _f(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _criterion_slower(records: list[dict[str, Any]]) -> list[list[int]]:
    """(start, rest attitude) pairs whose criterion solve ended slower than the same rest attitude's t_opt (it is
    warm started from that maneuver, so it left for another local optimum)."""
    return [[r["index"], rest["rest"]] for r in records for rest in r["rests"]
            if _f(rest.get("t_criterion_s")) > _f(rest.get("t_opt_s"))]


def _coarse_winner(rest: dict[str, Any]) -> dict[str, Any] | None:
    """The N-interval solve the pipeline refined: the fastest Solve_Succeeded guess, the first on a tie."""
    best = None
    for s in rest["solves"]:
        if s["guess"] in _NOT_GUESSES or s["status"] != "Solve_Succeeded":
            continue
        if best is None or s["t_s"] < best["t_s"]:
            best = s
    return best


def summarize(records: list[dict[str, Any]], bound_records: list[dict[str, Any]], meta: dict[str, Any]) -> dict[str,
                                                                                                            Any]:
    """The study's figures (JSON-ready) from its per-start records and the bound file's records."""
    from baselines.optimal.solve import guess_kind

    records = sorted(records, key=lambda r: r["index"])
    imp = {key: [(r[f"bound_{key}"] - r[key]) / r[f"bound_{key}"] for r in records]
           for key in ("t_opt_s", "t_criterion_s")}
    improvement: dict[str, Any] = {}
    for key, v in imp.items():
        fin = [x for x in v if math.isfinite(x)]
        improved = [x for x in fin if x > NOISE]
        improvement[key] = {
            "starts": len(fin), "improved_by_more_than_0.1%": int(sum(x > MEANINGFUL for x in fin)),
            "improved_beyond_noise": len(improved), "improved_at_all": int(sum(x > 0 for x in fin)),
            "slower_beyond_noise": int(sum(x < -NOISE for x in fin)), "all": _stats(fin),
            "improved": _stats(improved),
            "per_start": {str(r["index"]): x for r, x in zip(records, v, strict=True) if x > NOISE},
            # t_f / bound on start i grows by the factor bound_i / wide_i
            "ratio_factor": _stats([1 / (1 - x) for x in fin])}
    wins: dict[str, int] = {}
    reached: dict[str, int] = {}
    statuses: dict[str, dict[str, int]] = {}
    pairs = pairs_won = 0
    for r in records:
        for rest in r["rests"]:
            for s in rest["solves"]:
                kind = guess_kind(s["guess"])
                statuses.setdefault(kind, {})
                statuses[kind][s["status"]] = statuses[kind].get(s["status"], 0) + 1
            w = _coarse_winner(rest)
            if w is None:
                continue
            pairs += 1
            best_by_kind: dict[str, float] = {}
            for s in rest["solves"]:
                if s["guess"] not in _NOT_GUESSES and s["status"] == "Solve_Succeeded":
                    k = guess_kind(s["guess"])
                    best_by_kind[k] = min(best_by_kind.get(k, math.inf), s["t_s"])
            top = [k for k, t in best_by_kind.items() if t <= w["t_s"] * (1 + NOISE)]
            for k in top:
                reached[k] = reached.get(k, 0) + 1
            default = min((best_by_kind.get(k, math.inf) for k in _DEFAULT_KINDS), default=math.inf)
            if w["t_s"] < default * (1 - NOISE):  # the default guesses missed this optimum: a win for who found it
                pairs_won += 1
                others = min((t for k, t in best_by_kind.items() if k != "perturbed"), default=math.inf)
                for k in top:  # a perturbation found it only if it beat every other guess (it starts from the best)
                    if k != "perturbed" or w["t_s"] < others * (1 - NOISE):
                        wins[k] = wins.get(k, 0) + 1
    # the default guesses (solved first, drawn as in the bound's run) against the bound file's same solves
    same = close = compared = 0
    for r, b in zip(records, (bound_records[r["index"]] for r in records), strict=True):
        for rest, brest in zip(r["rests"], b["rests"], strict=True):
            for s, bs in zip(rest["solves"], brest["solves"], strict=False):
                if bs["guess"] in _NOT_GUESSES or s["guess"] != bs["guess"]:
                    break
                compared += 1
                same += s["t_s"] == bs["t_s"] and s["status"] == bs["status"]
                close += s["status"] == bs["status"] and abs(s["t_s"] - bs["t_s"]) <= 1e-9 * abs(bs["t_s"])
    walls = [r["wall_time_s"] for r in records]
    solves = [len(rest["solves"]) for r in records for rest in r["rests"]]
    return {
        "meta": meta, "starts": len(records), "indices": [r["index"] for r in records],
        "improvement": improvement, "wins": dict(sorted(wins.items(), key=lambda kv: -kv[1])),
        "reached_best": dict(sorted(reached.items(), key=lambda kv: -kv[1])), "rest_pairs": pairs,
        "rest_pairs_won": pairs_won,
        "statuses": statuses,
        "best_rest_changed": int(sum(r.get("best_rest") != bound_records[r["index"]].get("best_rest")
                                     for r in records)),
        "default_guesses_reproduced": {"compared": compared, "bit_identical": same, "within_1e-9": close},
        "wall_time_per_start_s": _stats(walls), "wall_time_total_s": float(sum(walls)),
        "solves_per_rest": _stats([float(n) for n in solves]),
        "replays_meet_criterion": int(sum(bool(r.get("fine_meets_criterion")) for r in records)),
        "criterion_replays_meet": int(sum(bool(r.get("criterion_fine_meets")) for r in records)),
        "criterion_slower_than_rest": {"bound_all": _criterion_slower(bound_records),
                                       "wide": _criterion_slower(records)},
        "margin": {"bound_all": margins(bound_records), "bound_same_starts": margins(
            [bound_records[r["index"]] for r in records]), "wide": margins(records)},
    }


def _pct(x: float) -> str:
    return "-" if not math.isfinite(x) else f"{100 * x:.2f} %"


def _pairs(p: list[list[int]]) -> str:
    return f"{len(p)} ({', '.join(f'{i}/{k}' for i, k in p[:8])}{', ...' if len(p) > 8 else ''})" if p else "none"


def _rel(x: float) -> str:
    """A relative change: in % when it shows there, else in scientific notation (solver-noise sizes)."""
    return _pct(x) if not math.isfinite(x) or abs(x) >= 1e-4 or x == 0 else f"{x:.1e}"


def table(s: dict[str, Any]) -> str:
    """The study's figures as Markdown (the docs' generated block and the report's body)."""
    from baselines.reporting import markdown_table

    m, n = s["meta"], s["starts"]
    which = f"the first {n}" if s["indices"] == list(range(n)) else f"start(s) {s['indices']}"
    head = (f"{n} starts ({which} of `{m['bound']}`, each checked bit for bit), {m['guesses']} guesses per rest "
            f"attitude ({', '.join(f'{k} {v}' for k, v in m['plan'].items())}), both rest attitudes, "
            f"{'the bound file' if m.get('comparable') else 'NOT the bound file (times not comparable)'}'s "
            f"settings (N = {m['options']['intervals']} -> {2 * m['options']['intervals']}, "
            f"{m['options']['substeps']} RK4 substeps, tol {m['options']['tol']:g}); "
            f"{s['solves_per_rest']['median']:.0f} solves per rest attitude (median), wall time per start median "
            f"{s['wall_time_per_start_s']['median']:.0f} s, max {s['wall_time_per_start_s']['max']:.0f} s "
            f"({s['wall_time_total_s'] / 60:.0f} min in all, {m['workers']} worker(s) on the shared 2-core machine).")
    rows = []
    for key, label in (("t_opt_s", "t_opt (to rest)"), ("t_criterion_s", "t_criterion (the comparison's bound)")):
        i = s["improvement"][key]
        rows.append([label, f"{i['improved_by_more_than_0.1%']} / {i['starts']}",
                     f"{i['improved_beyond_noise']} / {i['starts']}", f"{i['improved_at_all']} / {i['starts']}",
                     f"{i['slower_beyond_noise']}",
                     _rel(i["all"]["median"]), _rel(i["all"]["p90"]), _rel(i["all"]["max"]),
                     f"{i['ratio_factor']['max']:.4f}"])
    imp = markdown_table(["time", "starts improved > 0.1 %", "improved > 1e-6", "improved at all (> 0)",
                          "slower > 1e-6",
                          "improvement median", "p90", "max",
                          "t_f / bound would grow by, max factor"], rows)
    per = s["improvement"]["t_opt_s"]["per_start"]
    detail = ("Starts where the wide multistart found a faster t_opt (relative improvement): "
              + (", ".join(f"{k}: {_pct(v)}" for k, v in sorted(per.items(), key=lambda kv: -kv[1])) or "none") + ".")
    kinds = sorted(s["statuses"], key=lambda k: (k in _NOT_GUESSES, k))
    krows = [[k, str(s["wins"].get(k, "-") if k not in _NOT_GUESSES else "-"),
              str(s["reached_best"].get(k, "-") if k not in _NOT_GUESSES else "-"),
              ", ".join(f"{st} {c}" for st, c in sorted(s["statuses"][k].items(), key=lambda kv: -kv[1]))]
             for k in kinds]
    kt = markdown_table(["guess kind", f"found it where the default guesses missed it (of {s['rest_pairs_won']} "
                                       "pairs)", f"reached the best N solve (of {s['rest_pairs']} start x rest pairs)",
                         "statuses"], krows)
    mrows = [[label, str(g["n"]), _pct(g["median"]), _pct(g["p90"]), _pct(g["max"]), str(g["above_0.1%"])]
             for label, g in ((f"bound file, all {s['margin']['bound_all']['n']} starts", s["margin"]["bound_all"]),
                              (f"bound file, these {n} starts", s["margin"]["bound_same_starts"]),
                              ("wide multistart, these starts", s["margin"]["wide"]))]
    mt = markdown_table(["criterion-set margin (t_opt - t_criterion) / t_opt", "starts", "median", "p90", "max",
                         "above 0.1 %"], mrows)
    rep = s["default_guesses_reproduced"]
    tail = (f"The default guesses, solved first, reproduce the bound file's N = {m['options']['intervals']} solves: "
            f"{rep['bit_identical']} of {rep['compared']} bit for bit, {rep['within_1e-9']} within 1e-9. "
            f"Faster rest attitude changed on {s['best_rest_changed']} starts. (start, rest attitude) pairs whose "
            f"criterion solve ended slower than its own t_opt (it left the warm start for another local optimum): "
            f"{_pairs(s['criterion_slower_than_rest']['wide'])} here, "
            f"{_pairs(s['criterion_slower_than_rest']['bound_all'])} in the bound file. Replays at <= 0.05 s "
            f"meeting the criterion: {s['replays_meet_criterion']} / {n} (to rest), "
            f"{s['criterion_replays_meet']} / {n} (criterion solves).")
    return "\n\n".join([head, imp, detail, kt, mt, tail])


def _read_jsonl(path: Path) -> Iterator[dict[str, Any]]:
    if not path.exists():
        return
    for line in path.read_text().splitlines():
        try:
            yield json.loads(line)
        except json.JSONDecodeError:  # a line cut by an interrupted run: that start is solved again
            continue


def _append(path: Path, rec: dict[str, Any]) -> None:
    with path.open("a") as f:
        f.write(json.dumps(rec, allow_nan=True) + "\n")
        f.flush()
        os.fsync(f.fileno())


def _worker(args: tuple[int, list[float], list[float], list[float], dict[str, Any], int]) -> dict[str, Any]:
    from baselines.optimal.cli import solve_start
    from baselines.optimal.solve import OptimalOptions

    index, x0, target, sigma, opts, seed = args
    return solve_start(index, np.asarray(x0), np.asarray(target), np.asarray(sigma), OptimalOptions(**opts), seed)


def main(argv: list[str] | None = None) -> int:
    from baselines.optimal.ceiling import SHIPPED, shipped_bound
    from baselines.optimal.cli import _atomic_json, _one_thread_per_worker, starts
    from baselines.optimal.solve import OptimalOptions, min_wide, wide_plan
    from ssap_env.params import SpacecraftParams

    parser = argparse.ArgumentParser(prog="python -m baselines.optimal.multistart",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--bound", default="s12345_n200",
                        help="the bound to test: a shipped name (%(default)s) or a results.json (default %(default)s)")
    parser.add_argument("--seed", type=int, default=None, help="the starts' seed; must be the bound file's "
                                                                   "(default: the bound file's)")
    parser.add_argument("--starts", type=int, default=50, help="the first N starts of the bound file (default 50)")
    parser.add_argument("--indices", type=int, nargs="+", default=None, metavar="I",
                        help="these starts of the bound file instead of the first --starts (e.g. where a policy "
                             "flew faster than the bound)")
    parser.add_argument("--guesses", type=int, default=24, help="guesses per rest attitude (default %(default)s)")
    parser.add_argument("--workers", type=int, default=1, help="processes (default 1)")
    parser.add_argument("--out", type=Path, default=Path("results/bound_multistart"))
    parser.add_argument("--intervals", type=int, default=None, help="override the bound file's N (tests only: the "
                                                                      "times are then not comparable)")
    parser.add_argument("--substeps", type=int, default=None, help="override the bound file's RK4 substeps (tests)")
    parser.add_argument("--report-only", action="store_true", help="solve nothing; summarize the finished starts")
    args = parser.parse_args(argv)
    path = shipped_bound(args.bound) if args.bound in SHIPPED else Path(args.bound)
    if path.is_dir():
        path = path / "results.json"
    if not path.is_file():
        parser.error(f"--bound: no bound file at {path} (a shipped name: {', '.join(SHIPPED)}, or a results.json)")
    bound = json.loads(path.read_text())
    bmeta, brecs = bound.get("meta", {}), bound.get("starts")
    if not isinstance(brecs, list) or [r.get("index") for r in brecs] != list(range(len(brecs))):
        parser.error(f"--bound: {path} is not an optimal-results file with starts 0..n-1")
    if not 1 <= args.starts <= len(brecs):
        parser.error(f"--starts must be an integer in [1, {len(brecs)}] (the bound file's starts), got {args.starts}")
    if args.indices is not None and not all(0 <= i < len(brecs) for i in args.indices):
        parser.error(f"--indices must be start indices in [0, {len(brecs) - 1}] (the bound file's starts), got "
                     f"{args.indices}")
    indices = sorted(set(args.indices)) if args.indices is not None else list(range(args.starts))
    if args.workers < 1:
        parser.error(f"--workers must be a positive integer, got {args.workers}")
    opts = {k: v for k, v in bmeta.get("options", {}).items() if k in _SOLVER_FIELDS}
    for name in ("intervals", "substeps"):
        if getattr(args, name) is not None:
            opts[name] = getattr(args, name)
    try:
        base = OptimalOptions(**opts)
    except ValueError as e:
        parser.error(f"--intervals/--substeps: {e}")
    lowest = min_wide(base.multistart)
    if args.guesses < lowest:
        parser.error(f"--guesses must be an integer >= {lowest} (the bound's {2 + base.multistart} default guesses "
                     f"plus one of each of the {lowest - 2 - base.multistart} wide kinds), got {args.guesses}")
    options = OptimalOptions(**{**opts, "wide": args.guesses})
    if bmeta.get("sampler", "compare") != "compare":
        parser.error(f"--bound: {path} was not made with the compare sampler (made by {bmeta.get('command')!r})")
    if SpacecraftParams.coerce(bmeta.get("params")) != SpacecraftParams():
        parser.error(f"--bound: {path} was solved for other spacecraft parameters than the defaults the study uses")
    seed = int(bmeta.get("seed", 12345))
    if args.seed is not None and args.seed != seed:
        parser.error(f"--seed must be the bound file's seed {seed} (its starts are env.reset(seed={seed} + i)), "
                     f"got {args.seed}")
    x0, tau, sigma = starts(indices[-1] + 1, seed, "compare")
    for i in indices:
        if not np.array_equal(np.asarray(brecs[i]["x0"], dtype=np.float64), x0[i]):
            parser.error(f"--bound: start {i} of {path} is not start {i} of seed {seed}")
    shown = f"baselines/optimal/data/{path.name}" if args.bound in SHIPPED else str(path)
    command = "python -m baselines.optimal.multistart " + " ".join(argv if argv is not None else sys.argv[1:])
    meta = {"command": command, "bound": shown, "bound_command": bmeta.get("command", "?"), "seed": seed,
            "guesses": args.guesses, "plan": {"analytic": 1, "interpolated": 1, "random": base.multistart,
                                              **wide_plan(args.guesses, base.multistart)},
            "options": asdict(options), "workers": args.workers,
            "comparable": all(bmeta.get("options", {}).get(k) == v for k, v in opts.items())}
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    meta_path, jsonl = out / "meta.json", out / "starts.jsonl"
    if meta_path.exists():
        old = json.loads(meta_path.read_text())
        if old["options"] != meta["options"] or old["bound"] != meta["bound"]:
            parser.error(f"--out: {out} holds a study with other settings ({old['command']!r}); use another --out")
        meta["command"] = old["command"]  # the study's first command; workers may differ between runs
    else:
        _atomic_json(meta_path, meta)
    wanted = set(indices)
    done = {r["index"]: r for r in _read_jsonl(jsonl) if r["index"] in wanted}
    for i, r in done.items():
        if not np.array_equal(np.asarray(r["x0"], dtype=np.float64), x0[i]):
            raise ValueError(f"{jsonl}: start {i} is not start {i} of seed {seed}; remove the file")
    todo = [] if args.report_only else [i for i in indices if i not in done]
    jobs = [(i, x0[i].tolist(), tau[i].tolist(), sigma.tolist(), asdict(options), seed) for i in todo]

    def keep(rec: dict[str, Any]) -> None:
        b = brecs[rec["index"]]
        rec.update(bound_t_opt_s=b["t_opt_s"], bound_t_criterion_s=b.get("t_criterion_s", math.nan))
        _append(jsonl, rec)
        done[rec["index"]] = rec
        print(f"start {rec['index']}: t_opt {rec['t_opt_s']:.4f} s (bound {b['t_opt_s']:.4f}), "
              f"{rec['wall_time_s']:.0f} s", file=sys.stderr, flush=True)

    if args.workers == 1:
        for job in jobs:
            keep(_worker(job))
    else:
        import multiprocessing

        with ProcessPoolExecutor(args.workers, mp_context=multiprocessing.get_context("spawn"),
                                 initializer=_one_thread_per_worker) as pool:
            for fut in as_completed([pool.submit(_worker, j) for j in jobs]):
                keep(fut.result())
    records = [done[i] for i in sorted(done)]
    summary = summarize(records, brecs, meta)
    _atomic_json(out / "summary.json", summary)
    _atomic_json(out / "results.json", best_known(records, meta))
    text = f"# The bound's wide multistart\n\nCommand: `{meta['command']}`\n\n{table(summary)}\n"
    (out / "report.md").write_text(text)
    print(text)
    return 0


def best_known(records: list[dict[str, Any]], meta: dict[str, Any]) -> dict[str, Any]:
    """The study's times as an optimal-results file (``DIR/results.json``, the format
    :func:`baselines.optimal.ceiling.load_bound` reads): per start its x0, t_opt and t_criterion, no
    trajectories. Shipped beside its bound (:data:`baselines.optimal.ceiling.WIDE`), it is where the
    comparison learns of an optimum faster than the bound's."""
    from ssap_env.params import SpacecraftParams

    keep = ("index", "x0", "t_opt_s", "t_criterion_s", "best_rest", "criterion_rest")
    return {"meta": {"command": meta["command"], "sampler": "compare", "seed": meta["seed"],
                     "bound": meta["bound"], "guesses": meta["guesses"], "options": meta["options"],
                     "params": SpacecraftParams().as_dict()},
            "starts": [{k: r[k] for k in keep if k in r} for r in records]}


if __name__ == "__main__":
    sys.exit(main())
