"""View-database benchmark: pose difference, feasible-view scans, one TD step.

Usage::

    python benchmarks/bench_views.py          # readable table
    python benchmarks/bench_views.py --json   # one JSON object

Figures are medians (time.perf_counter); the machine is noisy (10-40% run to run).
``feasible_scan_ms_*`` include extracting the current panorama's features (ORB), ranking the
stored views by their bags of visual words (``rank_ms_*``: the current panorama's words and
one (V, W) product) and verifying the :data:`~core.views.scan.TOP_K` best candidates with the
full pose difference; ``feasible_scan_ms_43_exhaustive`` verifies all 43 without ranking (what
the live app does by default). ``build_index_s_1000`` draws the vocabulary and computes the
1,000 views' vectors. ``reward_to_scene_ms`` is
:mod:`bench_teach`'s figure (the live teaching service and viser scene on a temporary SQLite
database: from a Reward click to the recoloured squares being sent).

BLAS runs on one thread (``OMP_NUM_THREADS=1`` unless set), as in the other benchmarks: the
feature matching is a matrix product, and on a two-core machine shared with another job
OpenBLAS's second thread waits for a core, which makes a 0.5 ms product take 15-35 ms.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from core.sim.camera import render_panorama  # noqa: E402
from core.sim.lighting import Lighting  # noqa: E402
from core.views.posediff import extract_features, pose_difference  # noqa: E402
from core.views.scan import StoredViewIndex, scan  # noqa: E402
from core.views.td import epsilon_rejection, td_update  # noqa: E402
from core.world import load_world  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bench_teach  # noqa: E402  (this folder: the live half of the figures)


def _median_ms(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return float(np.median(times) * 1e3)


def run() -> dict[str, float]:
    """All figures, as a dict."""
    world = load_world()
    rng = np.random.default_rng(0)
    xy = np.asarray(world.nodes.xy)
    light = Lighting.neutral()
    picks = rng.integers(len(xy), size=1000)
    panos = [render_panorama(world, (*xy[i], rng.uniform(-np.pi, np.pi)), light) for i in picks]
    feats = [extract_features(p) for p in panos]
    query_pano = render_panorama(world, (xy[picks[0]][0] + 0.6, xy[picks[0]][1], 0.4), light)
    query = extract_features(query_pano)
    pair_ms = _median_ms(lambda: pose_difference(feats[0], query), 200)
    extract_ms = _median_ms(lambda: extract_features(query_pano), 50)
    idx43 = StoredViewIndex.build(feats[:43], np.random.default_rng(2))
    start = time.perf_counter()
    idx1000 = StoredViewIndex.build(feats, np.random.default_rng(2))
    build_1000_s = time.perf_counter() - start
    rank43 = _median_ms(lambda: idx43.ranking(query), 50)
    rank1000 = _median_ms(lambda: idx1000.ranking(query), 50)
    scan43 = _median_ms(lambda: scan(extract_features(query_pano), idx43), 50)
    scan1000 = _median_ms(lambda: scan(extract_features(query_pano), idx1000), 50)
    scan43_all = _median_ms(lambda: scan(extract_features(query_pano), idx43, top_k=43), 20)
    values = rng.uniform(-1e-7, 1e-7, 43)
    active = np.array([3, 9, 17])
    nxt = np.array([9, 17, 21, 30])
    step_rng = np.random.default_rng(1)

    def step() -> None:
        epsilon_rejection(values, active, 0.5, step_rng)
        td_update(values, active, -1.0, nxt, 0.9, 0.9)

    td_us = _median_ms(step, 5000) * 1e3
    with contextlib.redirect_stdout(sys.stderr):  # viser's banner: keep stdout for figures
        reward_ms = bench_teach.run(repeats=20)["reward_to_scene_ms"]
    return {
        "pose_diff_ms": pair_ms,
        "extract_features_ms": extract_ms,
        "rank_ms_43": rank43,
        "rank_ms_1000": rank1000,
        "build_index_s_1000": build_1000_s,
        "feasible_scan_ms_43": scan43,
        "feasible_scan_ms_43_exhaustive": scan43_all,
        "feasible_scan_ms_1000": scan1000,
        "td_step_us": td_us,
        "reward_to_scene_ms": reward_ms,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    res = run()
    if args.json:
        print(json.dumps(res))
        return
    for k, v in res.items():
        print(f"{k:34s} {v:.3f}")


if __name__ == "__main__":
    main()
