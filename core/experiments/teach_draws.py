"""The teaching experiment over several capture draws (``--capture-seeds N``): the summary.

The capture seed draws the capture grid's headings, so every panorama, every pose difference
and the image areas built from them; on the built-in map the planner's values reach room A
from 0.78-1.00 of the poses depending on the draw (``docs/results/teach/capture_seeds/``).
One draw's figures are therefore a draw too. :func:`summarise_draws` pools the runs of each
draw (each a whole ``results.json`` of :func:`core.experiments.teach.run_draw`) into the
figures a reader compares: per task and policy the mean success over the draws with its
standard error, each draw's mean over its learning seeds, and how many of all the runs
(draws x learning seeds) reach 0.95; beside them the planner's values per draw (what each
draw's areas allow). :func:`write_summary` writes them as ``results.json``, ``report.md``
and ``draws.png``.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from core.views.td import TDParams

__all__ = ["TARGET", "summarise_draws", "unlike_the_paper", "write_summary"]

TARGET = 0.95
"""The success the issue asks for per task; the summary counts the runs that reach it."""


def _mean_and_stderr(values: Sequence[float]) -> tuple[float, float | None]:
    """The mean and its standard error (sample standard deviation / sqrt n; None for n = 1)."""
    x = np.asarray(values, dtype=np.float64)
    if len(x) < 2:
        return float(x.mean()), None
    return float(x.mean()), float(x.std(ddof=1) / np.sqrt(len(x)))


def summarise_draws(draws: Sequence[dict]) -> dict[str, object]:
    """The pooled figures of one experiment run on several capture draws.

    Args:
        draws: one ``results.json`` dict per capture seed, all with the same tasks, policies
            and number of learning seeds.

    Returns:
        ``capture_seeds``, ``seeds`` (learning seeds per draw) and ``tasks``: per task
        ``success_rate`` (the first policy's mean over the draws, as in one draw's
        results), ``planner_success`` (mean) and ``planner_success_per_draw``,
        ``untrained_success_per_draw``, and per policy ``success_rate``,
        ``success_rate_stderr`` (over the draws' means), ``success_rate_per_draw``,
        ``runs_at_target`` of ``runs``, ``epochs_to_90_per_draw`` (each draw's mean
        curve), ``first_epoch_at_90_mean`` (each run's first epoch at 90%, epochs + 1 for
        the ``runs_never_at_90``: the paper's claim, run by run), ``teacher_signals``
        (mean); plus per draw the feasible views per pose, the poses with none and the
        false-feasibility rate.

    Raises:
        ValueError: no draws, or draws that differ in tasks, policies, learning seeds or
            learning parameters.
    """
    if not draws:
        raise ValueError("no capture draws to summarise")
    first = draws[0]
    shape = _shape(first)
    for d in draws[1:]:
        if _shape(d) != shape:
            raise ValueError(
                f"capture seed {d['seed']} was run with other tasks, policies, learning "
                f"seeds or parameters than capture seed {first['seed']}: {_shape(d)} "
                f"against {shape}"
            )
    never = first["params"]["epochs"] + 1  # a run's first epoch at 90% when it never was
    tasks: dict[str, object] = {}
    for task, entry in first["tasks"].items():
        policies: dict[str, object] = {}
        for pol in entry["policies"]:
            per_draw = [d["tasks"][task]["policies"][pol] for d in draws]
            means = [r["success_rate"] for r in per_draw]
            runs = [s for r in per_draw for s in r["success_rate_per_seed"]]
            mean, stderr = _mean_and_stderr(means)
            first_90 = [never if e is None else e
                        for r in per_draw for e in r["epochs_to_90_per_seed"]]  # fmt: skip
            policies[pol] = {
                "success_rate": mean,
                "success_rate_stderr": stderr,
                "success_rate_per_draw": means,
                "runs_at_target": sum(s >= TARGET for s in runs),
                "runs": len(runs),
                "epochs_to_90_per_draw": [r["epochs_to_90_mean_curve"] for r in per_draw],
                "first_epoch_at_90_mean": float(np.mean(first_90)),
                "runs_never_at_90": sum(e == never for e in first_90),
                "teacher_signals": float(np.mean([r["teacher_signals"] for r in per_draw])),
            }
        planner = [d["tasks"][task]["planner_success"] for d in draws]
        tasks[task] = {
            "success_rate": policies[next(iter(policies))]["success_rate"],
            "planner_success": float(np.mean(planner)),
            "planner_success_per_draw": planner,
            "untrained_success_per_draw": [d["tasks"][task]["untrained_success"] for d in draws],
            "policies": policies,
        }
    return {
        "capture_seeds": [d["seed"] for d in draws],
        "seeds": first["seeds"],
        "epochs": first["params"]["epochs"],
        "params": first["params"],
        "target": TARGET,
        "draws": [
            {
                "seed": d["seed"],
                "feasible_per_pose_mean": d["feasible_per_pose_mean"],
                "poses_without_feasible_view": d["poses_without_feasible_view"],
                "false_feasibility_rate": d["posediff"]["false_feasibility_rate"],
                "without_line_of_sight_rate": d["posediff"]["without_line_of_sight_rate"],
            }
            for d in draws
        ],
        "tasks": tasks,
    }


def _shape(results: dict) -> tuple:
    """What must agree between draws for their figures to pool."""
    tasks = tuple((t, tuple(e["policies"])) for t, e in results["tasks"].items())
    return tasks, results["seeds"], tuple(sorted(results["params"].items()))


def unlike_the_paper(params: dict) -> str:
    """``", learning: decay=0.975, epochs=100"`` for the parameters that are not the
    paper's (:class:`~core.views.td.TDParams`); empty when all are."""
    paper = TDParams().__dict__
    changed = [f"{k}={v:g}" for k, v in sorted(params.items()) if paper.get(k) != v]
    return f", learning: {', '.join(changed)}" if changed else ""


def _report(summary: dict) -> str:
    seeds = summary["capture_seeds"]
    lines = [
        "# Teaching experiment over capture draws",
        "",
        f"capture seeds {seeds[0]}-{seeds[-1]}, {summary['seeds']} learning seeds each"
        f"{unlike_the_paper(summary['params'])} ({summary['seconds']:.0f} s); each draw's "
        "own results in `capture_seed_S/`. Success is the fraction of capture poses from "
        "which the greedy policy reaches the room; "
        "*planner*: each view valued by minus its path length to the room (what the draw's "
        "areas allow).",
        "",
        "| seed | views feasible per pose (poses with none) | feasible but more than 45 "
        "degrees off / without line of sight |" + "".join(f" {t} |" for t in summary["tasks"]),
        "| --- | --- | --- |" + " --- |" * len(summary["tasks"]),
    ]
    for i, draw in enumerate(summary["draws"]):
        cells = ""
        for entry in summary["tasks"].values():
            pols = " / ".join(
                f"{p['success_rate_per_draw'][i]:.3f}" for p in entry["policies"].values()
            )
            cells += f" {pols}, planner {entry['planner_success_per_draw'][i]:.3f} |"
        lines.append(
            f"| {draw['seed']} | {draw['feasible_per_pose_mean']:.2f} "
            f"({draw['poses_without_feasible_view']}) | {draw['false_feasibility_rate']:.3f} / "
            f"{draw['without_line_of_sight_rate']:.3f} |" + cells
        )
    names = " / ".join(next(iter(summary["tasks"].values()))["policies"])
    epochs = summary["epochs"]
    mean_cells = at_target = first_90 = ""
    for entry in summary["tasks"].values():
        pols = entry["policies"].values()
        means = [f"{p['success_rate']:.3f} ± {p['success_rate_stderr'] or 0:.3f}" for p in pols]
        mean_cells += f" {' / '.join(means)}, planner {entry['planner_success']:.3f} |"
        at_target += " " + " / ".join(f"{p['runs_at_target']} of {p['runs']}" for p in pols) + " |"
        first_90 += " " + " / ".join(f"{p['first_epoch_at_90_mean']:.1f}" for p in pols) + " |"
    lines += [
        f"| mean ± standard error ({names}) | | |" + mean_cells,
        f"| runs at {summary['target']:.2f} or more | | |" + at_target,
        f"| first epoch at 90%, mean over the runs ({epochs + 1} if never) | | |" + first_90,
        "",
    ]
    return "\n".join(lines)


def _plot(path: Path, summary: dict) -> None:
    """Each draw's success per task and policy (dots), the mean (bar) and the planner (x)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = list(summary["tasks"])
    pols = list(next(iter(summary["tasks"].values()))["policies"])
    width = 0.8 / (len(pols) + 1)
    fig, ax = plt.subplots(figsize=(8, 4))
    for j, pol in enumerate([*pols, "planner"]):
        x = np.arange(len(tasks)) + (j - len(pols) / 2) * width
        for k, task in enumerate(tasks):
            entry = summary["tasks"][task]
            per_draw = (entry["planner_success_per_draw"] if pol == "planner"
                        else entry["policies"][pol]["success_rate_per_draw"])  # fmt: skip
            ax.bar(x[k], np.mean(per_draw), width, color=f"C{j}", alpha=0.35,
                   label=pol if k == 0 else None)  # fmt: skip
            ax.scatter(np.full(len(per_draw), x[k]), per_draw, color=f"C{j}",
                       marker="x" if pol == "planner" else "o", s=18, zorder=3)  # fmt: skip
    ax.axhline(summary["target"], color="k", ls=":", lw=1)
    ax.set_xticks(np.arange(len(tasks)), tasks)
    ax.set_ylim(0, 1.12)
    ax.set_ylabel("success rate")
    seeds = summary["capture_seeds"]
    ax.set_title(f"Success per capture draw (seeds {seeds[0]}-{seeds[-1]}); bars: the mean")
    ax.legend(fontsize=8, loc="upper center", ncol=len(pols) + 1)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_summary(out: Path, draws: Sequence[dict], seconds: float) -> dict[str, object]:
    """:func:`summarise_draws` into ``out/results.json``, ``out/report.md`` and
    ``out/draws.png``; returns the summary."""
    summary = summarise_draws(draws)
    summary["seconds"] = seconds
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(summary, indent=2))
    (out / "report.md").write_text(_report(summary))
    _plot(out / "draws.png", summary)
    return summary
