"""``pavlov experiment teach``: teach Room A, Room B and the Lab with the emulated teacher.

Pipeline: panoramas on the capture grid (:mod:`core.views.capture`), 43 stored views, the
pose difference between every capture pose and every stored view computed once and cached
(``DIR/posediff_cache.npz``, or the database with ``--db``) by pairs of capture poses, with
those the views ahead of the layout needed: a later run with the same map, captures and
estimator reads back every estimate it needs that was computed before (so another
``--policy``, ``--seeds`` or ``--areas`` computes none, another ``--views`` only the pairs
it has not had before); then each task learned independently with
epsilon-rejection and epsilon-greedy over ``--seeds`` learning seeds. Writes
``DIR/results.json``, ``DIR/report.md`` and the figures ``values_map.png`` (paper's Fig. 4),
``values_3d.png`` (Fig. 5), ``goal_views.png`` (Fig. 6), ``success.png`` and
``failures.png`` (the start poses the greedy policy fails from, beside the planner's:
:mod:`core.experiments.teach_failures`; ``results.json`` counts them by place). With
``--capture-seeds N`` all of it for each of N capture draws, each into
``DIR/capture_seed_S/``, and their summary in ``DIR`` (:mod:`core.experiments.teach_draws`).
Progress goes to stderr.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Callable
from dataclasses import fields
from pathlib import Path

import numpy as np

from core.experiments import args as arg_types
from core.experiments.teach_areas import area_report, area_variants
from core.experiments.teach_draws import unlike_the_paper, write_summary
from core.experiments.teach_failures import failing_starts, plot_failures
from core.geometry import line_of_sight
from core.views.cache import MemoryPoseDiffCache, PoseDiffCache
from core.views.capture import (
    CaptureSet,
    capture_digest,
    capture_grid,
    choose_stored_views,
    stored_view_layout,
)
from core.views.estimates import CachedEstimates, CaptureEstimates, compute_estimates
from core.views.posediff import ESTIMATOR_VERSION, PoseDiff
from core.views.td import TDParams
from core.views.teacher import EmulatedTeacher
from core.views.training import (
    build_view_world,
    destination_mask,
    greedy_reached,
    greedy_success,
    planner_values,
    train_task,
)
from core.views.values import init_values
from core.world import load_world
from core.world.model import World

TASKS: tuple[str, ...] = ("A", "B", "Lab")
PoseCacheFactory = Callable[[str, object, str], PoseDiffCache]
"""``(database URL, world, cache key)`` -> a pose-difference cache with ``flush()``."""
N_VIEWS = 43
"""Stored views by default, as in the paper."""

AREAS: dict[str, str] = {
    "images": "images",
    "oracle": "ideal",
    "images-in-sight": "images_in_sight",
    "images-plus-links-between-places": "images_plus_links_between_places",
    "images-in-sight-plus-links-between-places": "images_in_sight_plus_links_between_places",
}
"""``--areas`` choice -> the variant of :func:`~core.experiments.teach_areas.area_variants`
the tasks are learned on."""
LAST_EPOCHS = 10
"""Epochs at the end of training whose mean success is reported beside the last one's: each
seed's success swings from epoch to epoch, so the last epoch alone is a draw."""


def _log(msg: str) -> None:
    print(f"[teach] {msg}", file=sys.stderr, flush=True)


def experiment_capture(map_path: str | None, seed: int) -> tuple[World, CaptureSet]:
    """The experiment's world (``map_path`` or the built-in map) and its capture grid
    (headings from ``[seed, 0]``)."""
    world = load_world(map_path) if map_path else load_world()
    return world, capture_grid(world, np.random.default_rng([seed, 0]))


def experiment_layout(
    world: World,
    capture: CaptureSet,
    seed: int,
    *,
    doorway_views: bool = True,
    n_views: int = N_VIEWS,
    estimate: Callable[[int, int], PoseDiff] | None = None,
    prefetch: Callable[[list[tuple[int, int]]], object] | None = None,
    inner_views: bool = False,
) -> np.ndarray:
    """The experiment's ``n_views`` stored views (capture indices).

    With ``doorway_views``, :func:`~core.views.capture.stored_view_layout` (doorways and
    corridor junctions first; with ``estimate``, the views ahead along the corridors,
    :mod:`core.views.ahead`, about 10 s of pose differences on the built-in map; the rest
    spread by travel distance, corridors denser); without, farthest-point sampling over
    straight-line distance from a first view drawn from ``[seed, 1]``. ``prefetch`` is given
    the views ahead's pairs before they are read (see ``stored_view_layout``).
    """
    rng = np.random.default_rng([seed, 1])
    if doorway_views:
        return stored_view_layout(
            world, capture, n_views, rng, estimate, prefetch, inner_views=inner_views
        )
    return choose_stored_views(capture.poses[:, :2], n_views, rng)


def experiment_views(
    map_path: str | None,
    seed: int,
    *,
    doorway_views: bool = True,
    n_views: int = N_VIEWS,
    ahead: bool = True,
) -> tuple[World, CaptureSet, np.ndarray]:
    """:func:`experiment_capture` and :func:`experiment_layout`, the views ahead found by
    fresh pose differences when ``ahead``."""
    world, capture = experiment_capture(map_path, seed)
    estimate = CaptureEstimates(capture) if ahead else None
    views = experiment_layout(
        world, capture, seed, doorway_views=doorway_views, n_views=n_views, estimate=estimate
    )
    return world, capture, views


def posediff_quality(
    capture: CaptureSet, views: np.ndarray, cache, sight: np.ndarray | None = None
) -> dict[str, float]:
    """Direction error and false-feasibility rates of the cached estimates vs hidden poses
    (``cache`` keyed by capture poses: ``(current, views[v])``).

    ``false_feasibility_rate`` counts the feasible pairs whose direction is more than 45
    degrees off; with ``sight`` ((N, V) bool, :func:`views_in_sight`),
    ``without_line_of_sight_rate`` counts those whose view stands behind a wall (most of
    them point roughly the right way: the aliases seen through walls; a line through a
    wall's very end counts as blocked too), both over the feasible pairs."""
    errs, feas, false, n, hidden = [], 0, 0, 0, 0
    derr, at_ok, at_n = [], 0, 0
    p = capture.poses
    for s in range(len(capture)):
        for v, ci in enumerate(views):
            d = cache.get(s, int(ci))
            n += 1
            if not d.feasible:
                continue
            feas += 1
            hidden += int(sight is not None and not sight[s, v])
            delta = p[ci, :2] - p[s, :2]
            if d.at_view:
                at_n += 1
                at_ok += int(np.hypot(*delta) < 0.75)
            if np.isfinite(d.distance) and not d.at_view:
                derr.append(abs(d.distance - np.hypot(*delta)))
            if np.hypot(*delta) < 1e-9 or not np.isfinite(d.direction):
                continue
            truth = np.arctan2(delta[1], delta[0]) - p[s, 2]
            e = abs((d.direction - truth + np.pi) % (2 * np.pi) - np.pi)
            errs.append(np.degrees(e))
            false += int(e > np.radians(45.0))
    errs_a = np.array(errs) if errs else np.array([np.nan])
    out = {
        "pairs": n,
        "feasible_pairs": feas,
        "direction_error_deg_median": float(np.nanmedian(errs_a)),
        "direction_error_deg_p90": float(np.nanpercentile(errs_a, 90)),
        "false_feasibility_rate": false / max(feas, 1),
        "distance_error_m_median": float(np.median(derr)) if derr else None,
        "at_view_pairs": at_n,
        "at_view_correct_rate": at_ok / max(at_n, 1),
    }
    if sight is not None:
        out["without_line_of_sight_rate"] = hidden / max(feas, 1)
    return out


def views_in_sight(world: World, capture: CaptureSet, views: np.ndarray) -> np.ndarray:
    """(N, V) bool: a clear line from each capture pose to each stored view (hidden poses)."""
    xy = capture.poses[:, :2]
    return line_of_sight(xy, xy[np.asarray(views)], world.segments.a, world.segments.b)


def _reads_ideal(areas: str) -> bool:
    """Whether the ``--areas`` choice takes pairs from the ideal areas (``--oracle-radius``)."""
    return areas == "oracle" or "between-places" in areas


def oracle_estimates(world, capture, views, radius: float, sight: np.ndarray | None = None):
    """``estimate(s, v)`` whose feasibility the hidden poses decide: view ``v`` is feasible
    from capture pose ``s`` when it lies within ``radius`` metres in line of sight; the robot
    is at the view within 0.5 m; the direction is the true bearing. For the upper bound
    only -- never used by the live app. ``sight``: :func:`views_in_sight`, if the caller has
    it already."""
    p = capture.poses
    sight = views_in_sight(world, capture, views) if sight is None else sight

    def estimate(s: int, v: int) -> PoseDiff:
        delta = p[views[v], :2] - p[s, :2]
        dist = float(np.hypot(*delta))
        if dist < 0.5:
            return PoseDiff(0.0, float("nan"), 1, 1, 1.0, 0.0, True, True, dist)
        ok = bool(sight[s, v] and dist <= radius)
        bearing = float(np.arctan2(delta[1], delta[0]) - p[s, 2])
        return PoseDiff(0.0, bearing, 1, 1, 1.0, 0.0, False, ok, dist)

    return estimate


def _plots(out: Path, world, capture, views, values: dict[str, np.ndarray], curves) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    xy = capture.poses[views, :2]
    fig, ax = plt.subplots(figsize=(10, 7))
    for a, b in zip(world.segments.a, world.segments.b, strict=True):
        ax.plot([a[0], b[0]], [a[1], b[1]], "k-", lw=1)
    offsets = {"A": (0.0, 0.25), "Lab": (-0.25, -0.2), "B": (0.25, -0.2)}
    for task, vals in values.items():
        lo, hi = float(vals.min()), float(vals.max())
        g = (vals - lo) / (hi - lo + 1e-12)
        dx, dy = offsets.get(task, (0.0, 0.0))
        ax.scatter(
            xy[:, 0] + dx,
            xy[:, 1] + dy,
            c=1.0 - g,
            cmap="gray",
            vmin=0,
            vmax=1,
            marker="s",
            s=60,
            edgecolors="k",
            linewidths=0.5,
        )
    ax.set_aspect("equal")
    ax.set_title("Values per stored view (top: A, bottom-left: Lab, bottom-right: B; dark = high)")
    fig.savefig(out / "values_map.png", dpi=110)
    plt.close(fig)

    fig = plt.figure(figsize=(7, 6))
    ax3 = fig.add_subplot(projection="3d")
    ax3.scatter(values["A"], values["B"], values["Lab"])
    ax3.set_xlabel("A")
    ax3.set_ylabel("B")
    ax3.set_zlabel("Lab")
    fig.savefig(out / "values_3d.png", dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(len(values), 1, figsize=(10, 2.2 * len(values)))
    for ax, (task, vals) in zip(np.atleast_1d(axes), values.items(), strict=True):
        best = int(np.argmax(vals))
        ax.imshow(capture.panoramas[views[best]], cmap="gray", vmin=0, vmax=255)
        ax.set_title(f"{task}: top-valued view {best} (in {capture.rooms[views[best]] or '-'})")
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(out / "goal_views.png", dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 4))
    for (task, pol), c in curves.items():
        ax.plot(np.arange(1, len(c) + 1), c, label=f"{task} {pol}")
    ax.axhline(0.9, color="k", ls=":")
    ax.set_xlabel("epoch")
    ax.set_ylabel("greedy success rate")
    ax.legend(fontsize=7)
    fig.savefig(out / "success.png", dpi=110)
    plt.close(fig)


def cache_key(world: World, seed: int, capture: CaptureSet) -> str:
    """The name of a capture set's estimates, which are keyed by pairs of capture poses
    ``(current pose, pose of the stored view)``: the seed, a digest of the map and the capture
    poses (:func:`~core.views.capture.capture_digest`) and the estimator's version."""
    return (
        f"teach seed={seed} captures={len(capture)} "
        f"poses={capture_digest(world, capture)[:16]} estimator={ESTIMATOR_VERSION}"
    )


def _npz_cache(out: Path, key: str) -> MemoryPoseDiffCache:
    """``DIR/posediff_cache.npz`` when it was written for ``key``, else an empty cache."""
    path, key_path = out / "posediff_cache.npz", out / "posediff_cache.key"
    if path.exists() and key_path.exists() and key_path.read_text() == key:
        return MemoryPoseDiffCache.load(path)
    return MemoryPoseDiffCache()  # none yet, or built for other views or another estimator


def parser() -> argparse.ArgumentParser:
    """The command line of ``pavlov experiment teach``."""
    ap = argparse.ArgumentParser(prog="pavlov experiment teach", description=__doc__)
    ap.add_argument("--map", default=None, help="world JSON (default: the built-in office)")
    ap.add_argument(
        "--seed", type=arg_types.seed, default=0, help="capture headings and stored views"
    )
    ap.add_argument("--policy", choices=("rejection", "greedy", "both"), default="both")
    ap.add_argument("--seeds", type=arg_types.positive_int, default=5,
                    help="learning seeds per task and policy")  # fmt: skip
    ap.add_argument(
        "--move",
        choices=("paper", "estimated"),
        default="paper",
        help="paper: the neighbour nearest the target's position, as in the paper's "
        "emulation; estimated: the step follows D's estimated direction (image only)",
    )
    ap.add_argument(
        "--areas",
        choices=tuple(AREAS),
        default="images",
        help="images: feasibility from the pose difference of the panoramas; oracle: the "
        "hidden poses decide (line of sight within --oracle-radius), an upper bound on what "
        "the learning can do with ideal perception; images-in-sight, "
        "images-plus-links-between-places, images-in-sight-plus-links-between-places: the "
        "image areas less their pairs through walls, plus the ideal pairs between places "
        "(within --oracle-radius), or both (core.experiments.teach_areas; a diagnosis: the "
        "hidden poses decide part)",
    )
    ap.add_argument(
        "--oracle-radius",
        type=float,
        default=8.0,
        help="metres: the ideal areas (--areas oracle; the report's table of what areas allow)",
    )
    ap.add_argument(
        "--doorway-views",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="store a view in every open doorway and corridor junction, the rest spread "
        "by travel distance with corridors denser (without: by straight-line distance)",
    )
    ap.add_argument(
        "--ahead",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="with --doorway-views, also store the views ahead that let the robot go both "
        "ways along every corridor, found by the panoramas' pose differences "
        "(core.views.ahead; about 10 s)",
    )
    ap.add_argument(
        "--inner-views",
        action=argparse.BooleanOptionalAction,
        default=False,
        help="with --doorway-views, also store a view 2 m inside every room's open "
        "doorways (core.views.capture.inner_door_poses)",
    )
    ap.add_argument(
        "--views",
        type=int,
        default=N_VIEWS,
        help=f"stored views (default {N_VIEWS}, as in the paper)",
    )
    ap.add_argument(
        "--memory",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="the controller does not choose a target it has just abandoned again for 10 "
        "steps (core.views.memory; without: the paper's memoryless controller)",
    )
    ap.add_argument(
        "--end-at-goal",
        action=argparse.BooleanOptionalAction,
        default=False,
        help="an episode ends when the robot enters the destination (the teacher's +3 once) "
        "and the robot restarts at a random pose; without: an epoch is one trip of 100 "
        "steps and every step inside the destination is rewarded",
    )
    ap.add_argument(
        "--db",
        metavar="URL",
        default=None,
        help="keep the pose-difference estimates in this database (table pose_estimates) "
        "instead of DIR/posediff_cache.npz",
    )
    paper = TDParams()
    learning = ap.add_argument_group("learning (the paper's parameters by default)")
    for name, kind, what in (
        ("alpha", arg_types.positive_fraction, "learning rate at the first epoch"),
        ("gamma", arg_types.fraction, "discount"),
        ("epsilon", arg_types.fraction, "exploration at the first epoch"),
        ("decay", arg_types.positive_fraction, "alpha and epsilon are multiplied by this "
                                               "after every epoch"),
        ("epochs", arg_types.positive_int, "epochs (10 with --quick)"),
        ("steps", arg_types.positive_int, "steps per epoch"),
    ):  # fmt: skip
        metavar = "N" if kind is arg_types.positive_int else "X"
        learning.add_argument(f"--{name}", type=kind, default=None, metavar=metavar,
                              help=f"{what} (default {getattr(paper, name):g})")  # fmt: skip
    ap.add_argument("--out", required=True)
    ap.add_argument("--quick", action="store_true", help="10 epochs, 2 seeds")
    ap.add_argument(
        "--workers",
        type=arg_types.positive_int,
        default=os.cpu_count() or 1,
        help="processes computing the stored views' pose differences (default: one per core)",
    )
    ap.add_argument(
        "--capture-seeds",
        type=arg_types.positive_int,
        default=1,
        metavar="N",
        help="capture draws: with N > 1, the whole experiment for each capture seed from "
        "--seed to --seed + N - 1, each into DIR/capture_seed_S/, and their summary in "
        "DIR (results.json, report.md, draws.png); the figures depend on the draw more "
        "than on the learning seeds",
    )
    return ap


def main(argv: list[str] | None = None, pose_cache: PoseCacheFactory | None = None) -> int:
    """Run the teaching experiment; returns the process exit code.

    Args:
        argv: the command line (see ``--help``).
        pose_cache: ``pose_cache(db_url, world, key)`` -> a cache with ``flush()``, for
            ``--db`` (the ``pavlov`` command passes the database's; ``core`` knows none).
    """
    ap = parser()
    args = ap.parse_args(argv)
    if args.db is not None and pose_cache is None:
        raise SystemExit("--db needs the pavlov command: pavlov experiment teach --db URL")
    if args.seed + args.capture_seeds - 1 > arg_types.MAX_SEED:
        ap.error(f"argument --capture-seeds: --seed + N - 1 must be at most {arg_types.MAX_SEED}")
    out = Path(args.out)
    if args.capture_seeds == 1:
        run_draw(args, args.seed, out, pose_cache, ap)
        return 0
    t0 = time.perf_counter()
    draws = []
    for seed in range(args.seed, args.seed + args.capture_seeds):
        _log(f"capture seed {seed} ({seed - args.seed + 1} of {args.capture_seeds})")
        draws.append(run_draw(args, seed, out / f"capture_seed_{seed}", pose_cache, ap))
    write_summary(out, draws, time.perf_counter() - t0)
    _log(f"{args.capture_seeds} capture draws done in {time.perf_counter() - t0:.1f} s -> {out}")
    return 0


def learning_params(args: argparse.Namespace) -> TDParams:
    """The paper's :class:`TDParams` with the options given (``--quick``: 10 epochs unless
    ``--epochs`` says otherwise)."""
    given = {f.name: getattr(args, f.name) for f in fields(TDParams)}
    given = {k: v for k, v in given.items() if v is not None}
    if args.quick:
        given.setdefault("epochs", 10)
    return TDParams(**given)


def run_draw(
    args: argparse.Namespace,
    seed: int,
    out: Path,
    pose_cache: PoseCacheFactory | None,
    ap: argparse.ArgumentParser,
) -> dict[str, object]:
    """The whole experiment for one capture seed, written into ``out``; returns its
    ``results.json`` as a dict."""
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    world, capture = experiment_capture(args.map, seed)
    key = cache_key(world, seed, capture)
    cache = pose_cache(args.db, world, key) if args.db is not None else _npz_cache(out, key)
    estimates = CachedEstimates(CaptureEstimates(capture), cache)
    try:
        views = experiment_layout(
            world,
            capture,
            seed,
            doorway_views=args.doorway_views,
            n_views=args.views,
            estimate=estimates if args.ahead else None,
            # the layout's pose differences, all at once by the workers
            prefetch=lambda pairs: compute_estimates(estimates, pairs, args.workers),
            inner_views=args.inner_views,
        )
    except ValueError as err:  # --views out of range for this map's capture grid
        ap.error(f"argument --views: {err}")
    _log(
        f"{len(capture)} capture poses, {len(views)} stored views "
        f"({time.perf_counter() - t0:.1f} s)"
    )
    pairs = [(s, int(v)) for s in range(len(capture)) for v in views]
    compute_estimates(estimates, pairs, args.workers)
    done = estimates.computed
    if done:
        if isinstance(cache, MemoryPoseDiffCache):
            cache.save(out / "posediff_cache.npz")
            (out / "posediff_cache.key").write_text(key)
        else:
            cache.flush()
    _log(f"pose differences ready ({done} computed, {time.perf_counter() - t0:.1f} s)")
    sight = views_in_sight(world, capture, views)
    quality = posediff_quality(capture, views, cache, sight)
    image_world = build_view_world(capture, views, lambda s, v: cache.get(s, int(views[v])),
                                   move=args.move)  # fmt: skip
    ideal = oracle_estimates(world, capture, views, args.oracle_radius, sight)
    ideal_world = build_view_world(capture, views, ideal, move=args.move)
    variants = area_variants(image_world, ideal_world, sight)
    vw = variants[AREAS[args.areas]]
    destinations = {t: destination_mask(vw, EmulatedTeacher(world, t)) for t in TASKS}
    areas = area_report(variants, destinations, seed, memory=args.memory)
    params = learning_params(args)
    seeds = 2 if args.quick else args.seeds
    policies = ("rejection", "greedy") if args.policy == "both" else (args.policy,)
    results: dict[str, object] = {
        "map": world.name,
        "seed": seed,
        "seeds": seeds,
        "move": args.move,
        "areas": args.areas,
        "oracle_radius_m": args.oracle_radius if _reads_ideal(args.areas) else None,
        "doorway_views": bool(args.doorway_views),
        "views_ahead": bool(args.doorway_views and args.ahead),
        "inner_views": bool(args.doorway_views and args.inner_views),
        "memory": bool(args.memory),
        "end_at_goal": bool(args.end_at_goal),
        "params": params.__dict__,
        "n_views": len(views),
        "n_capture": len(capture),
        "feasible_per_pose_mean": float(vw.feasible_mask.sum(axis=1).mean()),
        "poses_without_feasible_view": int((vw.feasible_mask.sum(axis=1) == 0).sum()),
        "posediff": quality,
        "what_the_areas_allow": areas,
        "tasks": {},
    }
    final_values: dict[str, np.ndarray] = {}
    curves: dict[tuple[str, str], list[float]] = {}
    reached_runs: dict[str, list[np.ndarray]] = {}
    planner_reached: dict[str, np.ndarray] = {}
    for task in TASKS:
        teacher = EmulatedTeacher(world, task)
        entry: dict[str, object] = {"untrained_success": None, "policies": {}}
        for pol in policies:
            runs = [
                train_task(
                    vw,
                    teacher,
                    np.random.default_rng([seed, 7, s]),
                    policy=pol,
                    params=params,
                    memory=args.memory,
                    end_at_goal=args.end_at_goal,
                )
                for s in range(seeds)
            ]
            succ = np.array([r.success for r in runs])
            mean_curve = succ.mean(axis=0)
            e90 = [r.epochs_to_90 for r in runs]
            entry["policies"][pol] = {
                "success_rate": float(succ[:, -1].mean()),
                "success_rate_per_seed": succ[:, -1].tolist(),
                "success_rate_last_epochs": float(succ[:, -LAST_EPOCHS:].mean()),
                "success_per_epoch": mean_curve.tolist(),
                "epochs_to_90_per_seed": e90,
                "epochs_to_90_mean_curve": next(
                    (i + 1 for i, s in enumerate(mean_curve) if s >= 0.9), None
                ),
                "teacher_signals": int(np.mean([r.signals for r in runs])),
                "teacher_signals_per_seed": [r.signals for r in runs],
            }
            reached = [r.reached for r in runs]
            entry["policies"][pol]["failing_starts_by_place"] = failing_starts(capture, reached)
            curves[(task, pol)] = mean_curve.tolist()
            if pol == policies[0]:
                final_values[task] = runs[0].values.copy()
                reached_runs[task] = reached
            _log(f"{task} {pol}: success {succ[:, -1].mean():.3f}, epochs_to_90 {e90}")
        dest = destinations[task]
        untrained = init_values(1, len(views), np.random.default_rng([seed, 9]))[0]
        entry["untrained_success"] = greedy_success(
            vw, untrained, dest, np.random.default_rng([seed, 10]), memory=args.memory
        )
        planner_reached[task] = greedy_reached(
            vw, planner_values(vw, dest), dest, np.random.default_rng(seed), memory=args.memory
        )  # the draws of area_report's planner: the same success
        entry["planner_failing_starts_by_place"] = failing_starts(capture, [planner_reached[task]])
        allowed = areas[AREAS[args.areas]]["tasks"][task]
        entry["reachable"], entry["planner_success"] = allowed["bound"], allowed["planner_success"]
        entry["reachable_homing"] = allowed["homing_bound"]
        entry["success_rate"] = entry["policies"][policies[0]]["success_rate"]
        entry["epochs_to_90"] = {
            p: entry["policies"][p]["epochs_to_90_mean_curve"] for p in policies
        }
        results["tasks"][task] = entry
    results["seconds"] = time.perf_counter() - t0
    (out / "results.json").write_text(json.dumps(results, indent=2))
    _plots(out, world, capture, views, final_values, curves)
    plot_failures(out / "failures.png", world, capture, views, destinations, reached_runs,
                  planner_reached, policies[0])  # fmt: skip
    lines = [
        "# Teaching experiment",
        "",
        f"map {world.name}, {len(capture)} capture poses, {len(views)} stored views, "
        f"{seeds} seeds, move={args.move}, areas={args.areas}, "
        f"memory={'on' if args.memory else 'off'}, "
        f"end_at_goal={'on' if args.end_at_goal else 'off'}"
        + (f" (line of sight within {args.oracle_radius:g} m)" if _reads_ideal(args.areas) else "")
        + unlike_the_paper(params.__dict__),
        "",
        f"pose difference: {json.dumps(quality)}",
        f"feasible views per pose (mean): {results['feasible_per_pose_mean']:.2f}; "
        f"poses with none: {results['poses_without_feasible_view']}",
        "",
        f"| task | policy | success | mean of the last {LAST_EPOCHS} epochs | "
        "epochs to 90% (mean curve) | signals |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for task, entry in results["tasks"].items():
        for pol, r in entry["policies"].items():
            lines.append(
                f"| {task} | {pol} | {r['success_rate']:.3f} | "
                f"{r['success_rate_last_epochs']:.3f} | "
                f"{r['epochs_to_90_mean_curve']} | {r['teacher_signals']} |"
            )
        for label, key in (("untrained", "untrained_success"), ("planner's values",
                           "planner_success"), ("bound (reachable)", "reachable"),
                           ("homing bound", "reachable_homing")):  # fmt: skip
            lines.append(f"| {task} | {label} | {entry[key]:.3f} | - | - | - |")
    lines += [
        "",
        f"What the areas allow (ideal: line of sight within {args.oracle_radius:g} m; "
        "`core/experiments/teach_areas.py`):",
        "",
        "| areas | views per pose | "
        + " | ".join(f"{t} homing bound | {t} planner" for t in TASKS)
        + " |",
        "| --- | --- | " + " | ".join("--- | ---" for _ in TASKS) + " |",
    ]
    for name, row in areas.items():
        cells = " | ".join(
            f"{row['tasks'][t]['homing_bound']:.3f} | {row['tasks'][t]['planner_success']:.3f}"
            for t in TASKS
        )
        lines.append(f"| {name} | {row['feasible_per_pose']:.2f} | {cells} |")
    lines += [
        "",
        "*planner's values*: the greedy policy with each view valued by minus its path length to",
        "the destination (read from the hidden poses); *homing bound*: the fraction of poses",
        "from which some sequence of feasible targets reaches the destination; *bound*: the same",
        "where a robot with no feasible view may step to any neighbour (the controller's random",
        "steps there) -- no values and no teacher can do better with these areas.",
    ]
    (out / "report.md").write_text("\n".join(lines) + "\n")
    _log(f"done in {time.perf_counter() - t0:.1f} s -> {out}")
    return results


if __name__ == "__main__":
    from core.experiments.signals import run_main

    raise SystemExit(run_main(main, sys.argv[1:], "teach"))
