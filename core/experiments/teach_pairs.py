"""``pavlov experiment teach_pairs``: the pose difference over every pair of capture poses.

What perception gives the teaching experiment, measured pair by pair against the hidden
poses. For every ordered pair of capture poses (the current pose ``s``, a stored view at
pose ``v``) it keeps three estimates: the pose difference as used (features, or the column
check where the features fail), the features' estimate alone, and the column check's best
hypothesis whatever its reliability. From them:

- **recall and false areas**: the share of pairs in line of sight judged feasible, by
  distance, and the share of feasible pairs without line of sight or with the direction
  more than 45 degrees off;
- **door links**: pairs in different rooms in line of sight within 8 m, how many are
  feasible and how many have a *right* estimate (direction within 20 degrees, rotation
  within 8) from the features or the columns, feasible or not;
- **every capture pose a stored view**: the bound and the planner's success per task
  (:mod:`core.experiments.teach_areas`) when all poses are views;
- **the rotation across doors**: for the door links and for the pairs in one room in line of
  sight within 8 m, the share whose rotation the features or the columns get right, and the
  share of the features' directions that are right where their rotation is;
- **routes**: the feasible pairs by what made them so -- the features, the column check alone,
  or the two agreeing (:func:`routes`) -- with how many of each go through a wall, point more
  than 45 degrees off, or are right;
- **a perfect reliability test**: the same for the teaching experiment's 43 views when a
  pair is feasible exactly when it has line of sight and some right estimate, and what
  teaching (epsilon-rejection, the paper's parameters, :data:`TAUGHT_SEEDS` seeds) reaches
  on those areas.

Writes ``DIR/results.json`` and ``DIR/report.md``; the pair table is cached in
``DIR/pairs.npz`` (reused while the seed, the poses and ``ESTIMATOR_VERSION`` match). About
3.5 minutes with 2 workers on the built-in map (107,256 pairs; 212 s measured). Progress goes
to stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from core.experiments import args as arg_types
from core.experiments.teach import TASKS, experiment_capture, experiment_layout
from core.experiments.teach_areas import area_report
from core.geometry import line_of_sight, wrap_angle
from core.views.capture import CaptureSet
from core.views.columns import column_pose_difference, feasible_counts
from core.views.posediff import (
    ESTIMATOR_VERSION,
    PoseDiff,
    extract_features,
    match_bearings,
    match_features,
    pose_from_matches,
    with_column_estimate,
)
from core.views.teacher import EmulatedTeacher
from core.views.training import (
    ViewWorld,
    destination_mask,
    train_task,
    view_world_from_masks,
)
from core.world.model import World

TAUGHT_SEEDS = 3
"""Learning seeds per task for the teaching on the perfect reliability test's areas."""
RIGHT_DIRECTION_DEG = 20.0
RIGHT_ROTATION_DEG = 8.0
FALSE_DIRECTION_DEG = 45.0
DISTANCE_BINS_M: tuple[float, ...] = (0.0, 1.5, 3.0, 5.0, 8.0)
FIELDS: tuple[str, ...] = (
    "feasible", "at_view", "direction",
    "feat_feasible", "feat_rotation", "feat_direction",
    "col_rotation", "col_x", "col_y", "col_geometric", "col_agreeing", "col_conflicting",
)  # fmt: skip
"""The (N, N) arrays of the pair table: estimate of the view at pose v seen from pose s."""

_WORKER: dict[str, object] = {}
"""In a worker process: the features of every capture pose (set by :func:`_setup_worker`)."""


def _log(msg: str) -> None:
    print(f"[teach_pairs] {msg}", file=sys.stderr, flush=True)


def _setup_worker(map_path: str | None, seed: int) -> None:
    """Each worker renders the same capture grid (deterministic in ``seed``) once."""
    _, capture = experiment_capture(map_path, seed)
    _WORKER["features"] = [extract_features(p) for p in capture.panoramas]


def _rows(poses: list[int]) -> dict[int, np.ndarray]:
    """The pair-table rows of the current poses ``poses``: (len(FIELDS), N) each."""
    feats = _WORKER["features"]
    n = len(feats)
    out = {}
    for s in poses:
        row = np.full((len(FIELDS), n), np.nan)
        cur = feats[s]
        for v in range(n):
            if v == s:
                continue
            view = feats[v]
            if len(view.descriptors) < 2 or len(cur.descriptors) < 2:
                qi = ti = np.zeros(0, np.int64)
            else:
                qi, ti = match_features(cur, view)
            alone = pose_from_matches(view, cur, qi, ti, column_check=False)
            col = column_pose_difference(view.wall_columns, cur.wall_columns)
            used = with_column_estimate(view, cur, alone, col, match_bearings(view, cur, qi, ti))
            row[:, v] = (
                used.feasible, used.at_view, used.direction,
                alone.feasible, alone.rotation, alone.direction,
                *((col.rotation, *col.translation, col.geometric, col.agreeing,
                   col.conflicting) if col is not None else (np.nan, np.nan, np.nan, 0, 0, 0)),
            )  # fmt: skip
        out[s] = row
    return out


def pair_table(
    capture: CaptureSet, map_path: str | None, seed: int, workers: int
) -> dict[str, np.ndarray]:
    """The :data:`FIELDS` for every ordered pair of ``capture``'s poses; the diagonal says
    feasible and at the view. ``capture`` must be the grid of ``map_path`` and ``seed``:
    each of the ``workers`` processes renders it again rather than receive 25 MB of
    panoramas."""
    n = len(capture)
    table = {name: np.full((n, n), np.nan) for name in FIELDS}
    chunks = [list(range(k, n, 4 * workers)) for k in range(4 * workers)]
    done = 0
    with ProcessPoolExecutor(workers, initializer=_setup_worker, initargs=(map_path, seed)) as ex:
        for rows in ex.map(_rows, chunks):
            for s, row in rows.items():
                for k, name in enumerate(FIELDS):
                    table[name][s] = row[k]
            done += len(rows)
            _log(f"pairs: {done * (n - 1)}/{n * (n - 1)}")
    for name in ("feasible", "at_view", "feat_feasible"):
        np.fill_diagonal(table[name], 1.0)
    return table


def table_estimate(table: dict[str, np.ndarray]) -> Callable[[int, int], PoseDiff]:
    """``estimate(s, v)`` read from the pair table: the feasibility and ``at_view`` of the
    estimate used (:func:`~core.views.posediff.pose_difference`'s, which the rows hold) and
    its direction; the other fields are unknown (NaN or 0)."""
    feasible, at_view, direction = table["feasible"], table["at_view"], table["direction"]

    def estimate(s: int, v: int) -> PoseDiff:
        return PoseDiff(float("nan"), float(direction[s, v]), 0, 0, 0.0, float("nan"),
                        bool(at_view[s, v] > 0.5), bool(feasible[s, v] > 0.5))  # fmt: skip

    return estimate


def _truth(world: World, capture: CaptureSet) -> dict[str, np.ndarray]:
    """(N, N) distance (m), line of sight, true direction and rotation (rad) per pair."""
    p = capture.poses
    delta = p[None, :, :2] - p[:, None, :2]  # (s, v, 2): view minus current
    dist = np.linalg.norm(delta, axis=2)
    sight = line_of_sight(p[:, :2], p[:, :2], world.segments.a, world.segments.b)
    return {
        "dist": dist,
        "sight": sight,
        "direction": np.arctan2(delta[..., 1], delta[..., 0]) - p[:, None, 2],
        "rotation": p[None, :, 2] - p[:, None, 2],
    }


def _off(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a - b| wrapped to [0, pi] (NaN stays NaN)."""
    return np.abs(wrap_angle(a - b))


def _bounds(world: World, **worlds: ViewWorld) -> dict[str, dict[str, dict[str, float]]]:
    """Per view world, per task: the bounds and the planner's success (the teaching report's
    :func:`~core.experiments.teach_areas.area_report`, its random steps seeded with 0)."""
    first = next(iter(worlds.values()))
    dests = {t: destination_mask(first, EmulatedTeacher(world, t)) for t in TASKS}
    return {name: row["tasks"] for name, row in area_report(worlds, dests, 0).items()}


def taught_success(world: World, view_world: ViewWorld, seeds: int = TAUGHT_SEEDS,
                   seed: int = 0) -> dict[str, list[float]]:  # fmt: skip
    """Per task, the greedy success after teaching with epsilon-rejection and the paper's
    parameters, one entry per learning seed (generators ``[seed, 7, k]``, as in the teaching
    experiment)."""
    return {
        t: [
            train_task(
                view_world, EmulatedTeacher(world, t), np.random.default_rng([seed, 7, k])
            ).success[-1]
            for k in range(seeds)
        ]
        for t in TASKS
    }


def _right_parts(table: dict[str, np.ndarray], truth: dict[str, np.ndarray]
                 ) -> dict[str, np.ndarray]:  # fmt: skip
    """(N, N) bool per part of the features' and the columns' estimates: within
    :data:`RIGHT_DIRECTION_DEG` of the true direction, or :data:`RIGHT_ROTATION_DEG` of the
    true rotation."""
    col_dir = np.arctan2(table["col_y"], table["col_x"])
    return {
        "feat_direction": _off(table["feat_direction"], truth["direction"])
        < np.radians(RIGHT_DIRECTION_DEG),
        "feat_rotation": _off(table["feat_rotation"], truth["rotation"])
        < np.radians(RIGHT_ROTATION_DEG),
        "col_direction": _off(col_dir, truth["direction"]) < np.radians(RIGHT_DIRECTION_DEG),
        "col_rotation": _off(table["col_rotation"], truth["rotation"])
        < np.radians(RIGHT_ROTATION_DEG),
    }


ROUTES: tuple[str, ...] = ("features", "columns", "consensus")


def routes(table: dict[str, np.ndarray]) -> np.ndarray:
    """(N, N) int: what made each feasible pair of the table feasible, an index into
    :data:`ROUTES` (-1 where infeasible): the features' own test (a feasible pair the features
    find feasible is theirs: the column check only keeps or rejects it), else the column check
    feasible on its own, else the two estimates' agreement
    (:data:`~core.views.posediff.CONSENSUS`)."""
    used = table["feasible"] == 1
    col = feasible_counts(table["col_agreeing"], table["col_geometric"], table["col_conflicting"])
    route = np.where(table["feat_feasible"] == 1, 0, np.where(col, 1, 2))
    return np.where(used, route, -1)


def _route_figures(table: dict[str, np.ndarray], truth: dict[str, np.ndarray], off_diag: np.ndarray
                   ) -> dict[str, dict[str, int]]:  # fmt: skip
    """Per route (:func:`routes`), over the feasible pairs off the diagonal and not at the
    view: how many, how many without line of sight, how many more than
    :data:`FALSE_DIRECTION_DEG` off, and how many right (line of sight, within
    :data:`RIGHT_DIRECTION_DEG`)."""
    route = routes(table)
    moving = off_diag & (table["at_view"] != 1)
    off = _off(table["direction"], truth["direction"])
    sight = truth["sight"]
    out = {}
    for k, name in enumerate(ROUTES):
        pairs = moving & (route == k)
        out[name] = {
            "pairs": int(pairs.sum()),
            "without_line_of_sight": int((pairs & ~sight).sum()),
            "more_than_45_deg_off": int((pairs & (off > np.radians(FALSE_DIRECTION_DEG))).sum()),
            "right": int((pairs & sight & (off < np.radians(RIGHT_DIRECTION_DEG))).sum()),
        }
    return out


def _rotation_figures(right: dict[str, np.ndarray], pairs: np.ndarray
                      ) -> dict[str, float | int | None]:  # fmt: skip
    """Over the (N, N) bool ``pairs``: how often the features' and the columns' rotation is
    right, and how often the features' direction is right where their rotation is
    (``right``: :func:`_right_parts`)."""
    feat_rot, col_rot = right["feat_rotation"][pairs], right["col_rotation"][pairs]
    feat_dir = right["feat_direction"][pairs]
    return {
        "pairs": int(pairs.sum()),
        "features_rotation_right": float(feat_rot.mean()) if pairs.any() else 0.0,
        "columns_rotation_right": float(col_rot.mean()) if pairs.any() else 0.0,
        "features_direction_right_where_rotation_right": (
            float(feat_dir[feat_rot].mean()) if feat_rot.any() else None
        ),
    }


def summarise(world: World, capture: CaptureSet, table: dict[str, np.ndarray],
              views: np.ndarray) -> dict[str, object]:  # fmt: skip
    """The figures of the module docstring from a :func:`pair_table` (``views``: the
    teaching experiment's stored views, for the perfect reliability test)."""
    truth = _truth(world, capture)
    n = len(capture)
    off_diag = ~np.eye(n, dtype=bool)
    sight, dist = truth["sight"] & off_diag, truth["dist"]
    used = (table["feasible"] == 1) & off_diag
    alone = (table["feat_feasible"] == 1) & off_diag
    right = _right_parts(table, truth)
    feat_right = right["feat_direction"] & right["feat_rotation"]
    col_right = right["col_direction"] & right["col_rotation"]
    recall = {}
    for lo, hi in zip(DISTANCE_BINS_M[:-1], DISTANCE_BINS_M[1:], strict=True):
        band = sight & (dist > lo) & (dist <= hi)
        recall[f"{lo:g}-{hi:g} m"] = {
            "pairs": int(band.sum()),
            "feasible": float(used[band].mean()),
            "features_alone": float(alone[band].mean()),
        }
    wrong_way = _off(table["direction"], truth["direction"]) > np.radians(FALSE_DIRECTION_DEG)
    moving = used & (table["at_view"] != 1)
    rooms = np.asarray(capture.rooms, dtype=object)
    door = (rooms[:, None] != rooms[None, :]) & sight & (dist <= 8.0)
    at_view = (table["at_view"] == 1) | np.eye(n, dtype=bool)
    perfect = (sight & (used | feat_right | col_right)) | np.eye(n, dtype=bool)
    perfect_world = view_world_from_masks(capture, views, perfect[:, views], (dist < 0.5)[:, views])
    one_room = (rooms[:, None] == rooms[None, :]) & sight & (dist <= 8.0)
    bounds = _bounds(
        world,
        every_pose_a_view=view_world_from_masks(
            capture, np.arange(n), used | np.eye(n, dtype=bool), at_view
        ),
        perfect_reliability_test=perfect_world,
    )
    for task, runs in taught_success(world, perfect_world).items():
        bounds["perfect_reliability_test"][task]["taught_success_per_seed"] = runs
    return {
        "pairs": int(off_diag.sum()),
        "feasible_pairs": int(used.sum()),
        "recall_in_line_of_sight": recall,
        "feasible_without_line_of_sight": float((used & ~sight).sum() / max(used.sum(), 1)),
        "feasible_more_than_45_deg_off": float((moving & wrong_way).sum() / max(moving.sum(), 1)),
        "door_links": {
            "pairs": int(door.sum()),
            "feasible": int((door & used).sum()),
            "right_features": int((door & feat_right).sum()),
            "right_columns": int((door & col_right).sum()),
            "right_either": int((door & (feat_right | col_right)).sum()),
            "columns_geometric_median_when_right": float(
                np.median(table["col_geometric"][door & col_right])
            )
            if (door & col_right).any()
            else None,
        },
        "routes": _route_figures(table, truth, off_diag),
        "rotation": {
            "door_links": _rotation_figures(right, door),
            "one_room": _rotation_figures(right, one_room),
        },
        **bounds,
    }


def _report(results: dict[str, object]) -> str:
    lines = [
        "# The pose difference over every pair of capture poses",
        "",
        f"map {results['map']}, {results['n_capture']} capture poses, "
        f"{results['pairs']} ordered pairs, estimator version {results['estimator_version']}",
        "",
        f"feasible pairs: {results['feasible_pairs']}; of them without line of sight "
        f"{results['feasible_without_line_of_sight']:.3f}, direction more than 45 degrees off "
        f"{results['feasible_more_than_45_deg_off']:.3f}",
        "",
        "| line of sight, apart | pairs | feasible | features alone |",
        "| --- | --- | --- | --- |",
    ]
    for band, row in results["recall_in_line_of_sight"].items():
        lines.append(
            f"| {band} | {row['pairs']} | {row['feasible']:.3f} | {row['features_alone']:.3f} |"
        )
    d = results["door_links"]
    lines += [
        "",
        f"door links (different rooms, line of sight within 8 m): {d['pairs']} pairs, "
        f"{d['feasible']} feasible; a right estimate from the features {d['right_features']}, "
        f"from the columns {d['right_columns']}, from either {d['right_either']} (median "
        f"{d['columns_geometric_median_when_right']} geometric columns where the columns are "
        "right)",
        "",
        "| route to feasible (not at the view) | pairs | without line of sight | more than 45 "
        "degrees off | right |",
        "| --- | --- | --- | --- | --- |",
        *(
            f"| {name} | {r['pairs']} | {r['without_line_of_sight']} | "
            f"{r['more_than_45_deg_off']} | {r['right']} |"
            for name, r in results["routes"].items()
        ),
        "",
        "| areas | " + " | ".join(f"{t} bound | {t} planner" for t in TASKS) + " |",
        "| --- | " + " | ".join("--- | ---" for _ in TASKS) + " |",
    ]
    for name in ("every_pose_a_view", "perfect_reliability_test"):
        row = results[name]
        cells = " | ".join(
            f"{row[t]['bound']:.3f} | {row[t]['planner_success']:.3f}" for t in TASKS
        )
        lines.append(f"| {name} | {cells} |")
    taught = results["perfect_reliability_test"]
    lines += [
        "",
        "teaching on the perfect reliability test's areas (epsilon-rejection, the paper's "
        "parameters; success per seed): "
        + "; ".join(
            f"{t} " + ", ".join(f"{x:.3f}" for x in taught[t]["taught_success_per_seed"])
            for t in TASKS
        ),
        "",
        "| rotation, pairs in line of sight within 8 m | pairs | features' rotation right | "
        "columns' rotation right | features' direction right where their rotation is |",
        "| --- | --- | --- | --- | --- |",
    ]
    for name, row in results["rotation"].items():
        given = row["features_direction_right_where_rotation_right"]
        lines.append(
            f"| {name.replace('_', ' ')} | {row['pairs']} | {row['features_rotation_right']:.3f} "
            f"| {row['columns_rotation_right']:.3f} | "
            f"{'-' if given is None else f'{given:.3f}'} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="pavlov experiment teach_pairs", description=__doc__)
    ap.add_argument("--map", default=None)
    ap.add_argument("--seed", type=arg_types.seed, default=0)
    ap.add_argument("--workers", type=arg_types.positive_int, default=2)
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    world, capture = experiment_capture(args.map, args.seed)
    key = f"{args.seed}:{len(capture)}:{ESTIMATOR_VERSION}:{world.name}"
    cache = out / "pairs.npz"
    table = None
    if cache.exists():
        saved = np.load(cache, allow_pickle=False)
        if str(saved["key"]) == key:
            table = {name: saved[name] for name in FIELDS}
            _log("pair table read from pairs.npz (0 computed)")
    if table is None:
        table = pair_table(capture, args.map, args.seed, args.workers)
        np.savez_compressed(cache, key=np.array(key), **table)
    # the teaching experiment's views; the table holds the pose differences they need
    views = experiment_layout(world, capture, args.seed, estimate=table_estimate(table))
    results: dict[str, object] = {
        "map": world.name,
        "seed": args.seed,
        "n_capture": len(capture),
        "estimator_version": ESTIMATOR_VERSION,
        **summarise(world, capture, table, views),
    }
    results["seconds"] = time.perf_counter() - t0
    (out / "results.json").write_text(json.dumps(results, indent=2))
    (out / "report.md").write_text(_report(results))
    _log(f"done in {results['seconds']:.1f} s -> {out}")
    return 0


if __name__ == "__main__":
    from core.experiments.signals import run_main

    raise SystemExit(run_main(main, sys.argv[1:], "teach_pairs"))
