"""``pavlov experiment navigate``: the loop 3-4-5-6-1, three laps, POMDP vs dead reckoning.

Calibration first, from simulator runs on seeds disjoint from the evaluation seeds
(``--seed + 1000 ...``), the true pose used only to score them:

1. the odometry's distance scale (:func:`core.nav.executor.estimate_odometry_scale`),
   which the reactive layer then uses to drive one node per forward;
2. the action model with that reactive layer (``estimate_action_model``);
3. the observation model (:func:`core.nav.navigator.calibrate_observations`): the
   pose spread at observation events (a sample of it softens the expected features,
   ``StateObservationModel``) and the source's confusion ``[percept, true feature]``.

``--observation-model`` picks the navigator's confusion ``v``: ``table1`` (the paper),
``measured`` (step 3), or ``detector-confusion`` (a trained detector's held-out
confusion read from ``--confusion``, a ``docs/results/features/results.json``).

Then, for each seed, the robot starts at node 1 facing east and follows the route on
its belief (``pomdp``), on the odometric pose snapped to the nodes
(``odometry_only``, dead reckoning), on the belief without observations
(``prediction_only``) and with observations but the node-exact expected features
(``pomdp_node_features``, the ablation of the pose spread).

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

from core.experiments import args as arg_types
from core.labels import FEATURES
from core.nav.executor import ExecutorConfig, estimate_action_model, estimate_odometry_scale
from core.nav.map_model import world_model
from core.nav.navigator import (
    OBSERVATION_FLOOR,
    Navigator,
    RouteResult,
    calibrate_observations,
    default_observation_model,
    loop_route,
)
from core.nav.observation import TABLE1, ObservationModel
from core.world import load_world
from core.world.model import World

MODES = ("pomdp", "odometry_only", "prediction_only", "pomdp_node_features")
OBSERVATION_MODELS = ("table1", "measured", "detector-confusion")
DEFAULT_CONFUSION = "docs/results/features/results.json"
SPREAD_SAMPLES = 24
"""Pose offsets (of the measured events) that soften the expected features."""


def read_confusion(path: str | Path) -> np.ndarray:
    """``(4, 4)`` ``[percept, true feature]`` from a features ``results.json``.

    Prefers ``confusion_counts`` (so ``from_confusion`` smooths by counts), else
    ``confusion``; ``confusion_order`` must be ``core.labels.FEATURES``.
    """
    data = json.loads(Path(path).read_text())
    order = data.get("confusion_order", list(FEATURES))
    if list(order) != list(FEATURES):
        raise ValueError(f"{path}: confusion_order {order} is not {list(FEATURES)}")
    matrix = data.get("confusion_counts", data.get("confusion"))
    if matrix is None:
        raise ValueError(f"{path}: no 'confusion_counts' or 'confusion'")
    arr = np.asarray(matrix, dtype=np.float64)
    if arr.shape != (4, 4):
        raise ValueError(f"{path}: confusion must be 4 x 4, got {arr.shape}")
    return arr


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
    lines.append(
        f"Seeds: {results['seeds']}, laps: {results['laps']}, observations: "
        f"{results['observations']}, observation model: {results['observation_model']}."
    )
    lines.append("")
    lines.append("| mode | success_rate | localization_accuracy | mean_entropy (bits) |")
    lines.append("|---|---|---|---|")
    for mode in MODES:
        if mode not in results:
            continue
        r = results[mode]
        lines.append(
            f"| {mode} | {r['success_rate']:.2f} | {r['localization_accuracy']:.3f} "
            f"| {r['mean_entropy']:.2f} |"
        )
    calibration = results.get("observation_calibration", {})
    lines += [
        "",
        "Calibration (simulator runs on seeds disjoint from the evaluation seeds):",
        "",
        f"- odometry scale: {results.get('odometry_scale', 1.0):.4f} odometric m per true m",
        f"- action model: {results['action_model']}",
        f"- observation events measured: {calibration.get('events')}, |offset| p90 "
        f"{calibration.get('offset_abs_p90')}",
        f"- source confusion [percept, true feature at the pose]: "
        f"{calibration.get('confusion_counts')}",
        f"- pose-spread mismatch [feature at the pose, feature at the exact node]: "
        f"{calibration.get('mismatch_counts')}",
        f"- navigator confusion used (floor {results.get('observation_floor')}): "
        f"{np.round(results.get('confusion_used', []), 3).tolist()}",
        "",
        "![traces](traces.png)",
        "",
        "![entropy](entropy.png)",
        "",
    ]
    (out / "report.md").write_text("\n".join(lines))


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="pavlov experiment navigate")
    parser.add_argument("--map", default=None, help="map JSON (default: built-in office)")
    parser.add_argument("--seed", type=arg_types.seed, default=0)
    parser.add_argument(
        "--observations", choices=("oracle", "table1", "detector"), default="oracle"
    )
    parser.add_argument("--detector", default=None, help="feature-detector checkpoint")
    parser.add_argument("--observation-model", choices=OBSERVATION_MODELS, default="table1")
    parser.add_argument(
        "--confusion", default=DEFAULT_CONFUSION, help="results.json for detector-confusion"
    )
    parser.add_argument("--out", required=True)
    parser.add_argument("--seeds", type=arg_types.positive_int, default=10)
    parser.add_argument("--laps", type=arg_types.positive_int, default=3)
    parser.add_argument("--quick", action="store_true", help="2 seeds, 1 lap, small estimate")
    parser.add_argument(
        "--initial-belief",
        choices=("start", "uniform"),
        default="start",
        help="uniform: the robot starts not knowing where it is (observations must localise it)",
    )
    args = parser.parse_args(argv)
    seeds, laps, trials = (2, 1, 60) if args.quick else (args.seeds, args.laps, 400)
    world = load_world(args.map) if args.map else load_world()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    start = time.perf_counter()
    try:
        use_file = args.observation_model == "detector-confusion"
        confusion_file = read_confusion(args.confusion) if use_file else None
        scale = estimate_odometry_scale(world, args.seed + 1000, trials // 2)
        config = ExecutorConfig(odometry_scale=scale)
        noise = estimate_action_model(world, args.seed + 2000, trials, config)
        print(
            f"odometry scale {scale:.4f}; action model ({trials} forwards): {noise}",
            file=sys.stderr,
        )
        plain = world_model(world, noise)
        calibration = calibrate_observations(
            world,
            plain,
            args.observations,
            args.seed + 3000,
            trials,
            config=config,
            detector_path=args.detector,
        )
    except (OSError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    rng = np.random.default_rng(args.seed + 4000)
    events = calibration.offsets
    pick = rng.choice(len(events), min(SPREAD_SAMPLES - 1, len(events)), replace=False)
    spread = np.vstack([np.zeros((1, 3)), events[pick]])
    model = world_model(world, noise, spread)
    confusion = {
        "table1": TABLE1,
        "measured": calibration.confusion_counts,
        "detector-confusion": confusion_file,
    }[args.observation_model]
    soft = default_observation_model(model, confusion)
    node_only = ObservationModel.from_confusion(confusion, floor=OBSERVATION_FLOOR)
    print(f"calibrated ({time.perf_counter() - start:.0f}s)", file=sys.stderr)
    route = loop_route(world, laps=laps)
    runs: dict[str, list[RouteResult]] = {mode: [] for mode in MODES}
    for k in range(seeds):
        seed = args.seed + k
        for mode in MODES:
            try:
                navigator = Navigator(
                    world,
                    model,
                    mode="pomdp" if mode == "pomdp_node_features" else mode,
                    observations=args.observations,
                    seed=seed,
                    detector_path=args.detector,
                    observation_model=node_only if mode == "pomdp_node_features" else soft,
                    executor_config=config,
                )
            except (OSError, ValueError) as error:
                print(f"error: {error}", file=sys.stderr)
                return 2
            result = navigator.run_route(
                route, max_actions=220 * laps, initial_belief=args.initial_belief
            )
            runs[mode].append(result)
            print(
                f"seed {seed} {mode}: success={result.success} "
                f"loc={result.localization_accuracy:.2f} ({time.perf_counter() - start:.0f}s)",
                file=sys.stderr,
            )
    results = {
        "seeds": seeds,
        "laps": laps,
        "initial_belief": args.initial_belief,
        "observations": args.observations,
        "observation_model": args.observation_model,
        "confusion_used": ObservationModel.from_confusion(
            confusion, floor=OBSERVATION_FLOOR
        ).confusion.tolist(),
        "confusion_source": args.confusion if use_file else None,
        "observation_floor": OBSERVATION_FLOOR,
        "odometry_scale": scale,
        "action_model": {k: float(v) for k, v in asdict(noise).items()},
        "action_model_trials": trials,
        "observation_calibration": calibration.as_dict(),
        "pose_spread_samples": spread.round(4).tolist(),
        **{mode: _summary(runs[mode]) for mode in MODES},
    }
    results.update(
        {k: results["pomdp"][k] for k in ("success_rate", "localization_accuracy", "mean_entropy")}
    )
    (out / "results.json").write_text(json.dumps(results, indent=2))
    _plot(world, {mode: runs[mode][0] for mode in MODES}, out)
    _report(results, out)
    print(f"wrote {out / 'results.json'} ({time.perf_counter() - start:.0f}s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    from core.experiments.signals import run_main

    raise SystemExit(run_main(main, sys.argv[1:], "navigate"))
