"""``pavlov experiment navigate``: the loop 3-4-5-6-1, three laps, POMDP vs dead reckoning.

For each seed the robot starts at node 1 facing east (``world.starts["home"]``) and
follows the route on its belief (``mode="pomdp"``), then on the odometric pose
snapped to the nodes (``"odometry_only"``, the dead-reckoning baseline), then on the
belief without observations (``"prediction_only"``). The action model is first
estimated from simulator runs (:func:`core.nav.executor.estimate_action_model`).

Writes ``results.json``, ``traces.png`` (true and odometric paths, like the paper's
Figure 10), ``entropy.png`` (belief entropy at each observation event) and
``report.md`` to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from core.nav.executor import estimate_action_model
from core.nav.navigator import Navigator, RouteResult, loop_route
from core.nav.topology import TopologicalModel
from core.world import load_world
from core.world.model import World

MODES = ("pomdp", "odometry_only", "prediction_only")


def _summary(results: list[RouteResult]) -> dict:
    return {
        "success_rate": float(np.mean([r.success for r in results])),
        "localization_accuracy": float(np.mean([r.localization_accuracy for r in results])),
        "mean_entropy": float(np.mean([r.mean_entropy for r in results])),
        "goals_reached_ok": float(np.mean([sum(a["ok"] for a in r.arrivals) for r in results])),
        "runs": [
            {
                "success": r.success,
                "localization_accuracy": r.localization_accuracy,
                "mean_entropy": r.mean_entropy,
                "steps": r.steps,
                "collapses": r.collapses,
                "arrival_errors_m": [round(a["error_m"], 3) for a in r.arrivals],
            }
            for r in results
        ],
    }


def _draw_map(ax, world: World) -> None:
    for a, b in zip(world.segments.a, world.segments.b, strict=True):
        ax.plot([a[0], b[0]], [a[1], b[1]], color="k", lw=1)
    for name, index in world.nodes.landmarks.items():
        if name.isdigit():
            ax.annotate(name, world.nodes.xy[index], color="tab:red", fontsize=11)
    ax.set_aspect("equal")


def _plot(world: World, runs: dict[str, RouteResult], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(15, 6))
    for ax, mode in zip(axes, ("pomdp", "odometry_only"), strict=True):
        _draw_map(ax, world)
        run = runs[mode]
        true = np.asarray(run.trace_true)
        odo = np.asarray(run.trace_odometry)
        if len(true):
            ax.plot(true[:, 0], true[:, 1], color="tab:blue", lw=1, label="true path")
            ax.plot(odo[:, 0], odo[:, 1], color="tab:orange", lw=1, label="odometry")
        ax.set_title(f"{mode}: success={run.success}")
        ax.legend(loc="upper right")
    fig.tight_layout()
    fig.savefig(out / "traces.png", dpi=90)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(10, 3.5))
    for mode in ("pomdp", "prediction_only"):
        events = runs[mode].events
        ax.plot([e.step for e in events], [e.entropy_bits for e in events], label=mode, lw=1)
    ax.set_xlabel("simulator step (0.1 s)")
    ax.set_ylabel("belief entropy (bits)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "entropy.png", dpi=90)
    plt.close(fig)


def _report(results: dict, out: Path) -> None:
    lines = ["# Navigation: loop 3-4-5-6-1, three laps", ""]
    lines.append(f"Seeds: {results['seeds']}, observations: {results['observations']}.")
    lines.append(f"Estimated action model: {results['action_model']}")
    lines.append("")
    lines.append("| mode | success_rate | localization_accuracy | mean_entropy (bits) |")
    lines.append("|---|---|---|---|")
    for mode in MODES:
        r = results[mode]
        lines.append(
            f"| {mode} | {r['success_rate']:.2f} | {r['localization_accuracy']:.3f} "
            f"| {r['mean_entropy']:.2f} |"
        )
    lines += ["", "![traces](traces.png)", "", "![entropy](entropy.png)", ""]
    (out / "report.md").write_text("\n".join(lines))


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="pavlov experiment navigate")
    parser.add_argument("--map", default=None, help="map JSON (default: built-in office)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--observations", choices=("oracle", "table1", "detector"), default="oracle"
    )
    parser.add_argument("--detector", default=None, help="feature-detector checkpoint")
    parser.add_argument("--out", required=True)
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--laps", type=int, default=3)
    parser.add_argument("--quick", action="store_true", help="2 seeds, 1 lap, small estimate")
    args = parser.parse_args(argv)
    seeds, laps, trials = (2, 1, 60) if args.quick else (args.seeds, args.laps, 400)
    world = load_world(args.map) if args.map else load_world()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    start = time.perf_counter()
    noise = estimate_action_model(world, args.seed, trials)
    print(f"action model ({trials} forwards): {noise}", file=sys.stderr)
    model = TopologicalModel.from_world(world, noise)
    route = loop_route(world, laps=laps)
    runs: dict[str, list[RouteResult]] = {mode: [] for mode in MODES}
    for k in range(seeds):
        seed = args.seed + k
        for mode in MODES:
            try:
                navigator = Navigator(
                    world,
                    model,
                    mode=mode,
                    observations=args.observations,
                    seed=seed,
                    detector_path=args.detector,
                )
            except ValueError as error:
                print(f"error: {error}", file=sys.stderr)
                return 2
            result = navigator.run_route(route, max_actions=220 * laps)
            runs[mode].append(result)
            print(
                f"seed {seed} {mode}: success={result.success} "
                f"loc={result.localization_accuracy:.2f} ({time.perf_counter() - start:.0f}s)",
                file=sys.stderr,
            )
    results = {
        "seeds": seeds,
        "laps": laps,
        "observations": args.observations,
        "action_model": {k: float(v) for k, v in asdict(noise).items()},
        "action_model_trials": trials,
        **{mode: _summary(runs[mode]) for mode in MODES},
    }
    results.update(
        {k: results["pomdp"][k] for k in ("success_rate", "localization_accuracy", "mean_entropy")}
    )
    (out / "results.json").write_text(json.dumps(results, indent=2))
    _plot(world, {mode: runs[mode][0] for mode in MODES}, out)
    _report(results, out)
    print(f"wrote {out / 'results.json'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
