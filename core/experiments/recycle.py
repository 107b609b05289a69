"""``pavlov experiment recycle``: the trash can at A-D, several hunts each from the lab start.

Writes ``results.json`` (``success_rate`` overall and per position, path lengths),
``trajectories.png`` (one panel per position, like the paper's Figures 15 and 16)
and ``report.md`` to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from core.experiments import args as arg_types
from core.nav.recycle import RecycleResult, run_recycle
from core.world import load_world
from core.world.model import World


def _plot(world: World, runs: dict[str, list[RecycleResult]], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    positions = list(runs)
    fig, axes = plt.subplots(1, len(positions), figsize=(5 * len(positions), 5))
    for ax, position in zip(np.atleast_1d(axes), positions, strict=True):
        for a, b in zip(world.segments.a, world.segments.b, strict=True):
            ax.plot([a[0], b[0]], [a[1], b[1]], color="k", lw=1)
        for run in runs[position]:
            trace = np.asarray(run.trace)
            ax.plot(trace[:, 0], trace[:, 1], lw=1, alpha=0.8)
        can = world.trash_can().positions[position]
        ax.plot(*can, "o", color="gold", ms=10, mec="k")
        start = world.starts["lab"]
        ax.plot(start.x, start.y, "^", color="tab:green", ms=9)
        ax.set_xlim(17, 33)
        ax.set_ylim(3, 17)
        ax.set_aspect("equal")
        ok = sum(r.success for r in runs[position])
        ax.set_title(f"can at {position}: {ok}/{len(runs[position])}")
    fig.tight_layout()
    fig.savefig(out / "trajectories.png", dpi=80)
    plt.close(fig)


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="pavlov experiment recycle")
    parser.add_argument("--map", default=None)
    parser.add_argument("--seed", type=arg_types.seed, default=0)
    parser.add_argument("--runs", type=arg_types.positive_int, default=3,
                        help="hunts per can position")  # fmt: skip
    parser.add_argument("--out", required=True)
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args(argv)
    world = load_world(args.map) if args.map else load_world()
    can = world.trash_can()
    if can is None:
        print("error: the map has no trash can", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    n_runs = 1 if args.quick else args.runs
    runs: dict[str, list[RecycleResult]] = {}
    for position in sorted(can.positions):
        placed = world.with_trash_can_at(position)
        runs[position] = []
        for k in range(n_runs):
            result = run_recycle(placed, seed=args.seed + k)
            runs[position].append(result)
            print(
                f"can {position} run {k}: success={result.success} "
                f"path={result.path_length_m:.1f} m steps={result.steps}",
                file=sys.stderr,
            )
    per_position = {
        p: {
            "success_rate": float(np.mean([r.success for r in rs])),
            "path_lengths_m": [round(r.path_length_m, 2) for r in rs],
            "steps": [r.steps for r in rs],
            "final_distance_m": [round(r.final_distance_m, 3) for r in rs],
        }
        for p, rs in runs.items()
    }
    results = {
        "success_rate": float(np.mean([r.success for rs in runs.values() for r in rs])),
        "runs_per_position": n_runs,
        "positions": per_position,
        "labels": "oracle (trashcan_labels of visible_can at the true pose)",
    }
    (out / "results.json").write_text(json.dumps(results, indent=2))
    _plot(world, runs, out)
    lines = [
        "# Recycling: trash can at A-D, start 'lab'",
        "",
        "| can | success | path lengths (m) |",
        "|---|---|---|",
    ]
    lines += [
        f"| {p} | {v['success_rate']:.2f} | {v['path_lengths_m']} |"
        for p, v in per_position.items()
    ]
    lines += ["", "![trajectories](trajectories.png)", ""]
    (out / "report.md").write_text("\n".join(lines))
    return 0


if __name__ == "__main__":
    from core.experiments.signals import run_main

    raise SystemExit(run_main(main, sys.argv[1:], "recycle"))
