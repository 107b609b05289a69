"""Belief-update benchmark: one forward-action predict (CSR) + one correct (gather).

Synthetic topology: a torus grid of nodes (so forward is defined almost everywhere)
with a random 10% of its edges removed, which makes forward undefined in some
states and gives the states different expected features. S = 4 * nodes.

Usage::

    python benchmarks/bench_nav.py          # readable table
    python benchmarks/bench_nav.py --json   # one JSON object

Figures are medians over many single updates (time.perf_counter); the machine is
noisy, expect 10-40% run to run.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from core.nav.belief import uniform, update_or_reset
from core.nav.observation import ObservationModel, encode_features
from core.nav.topology import TopologicalModel, neighbor_features

SIZES: dict[str, tuple[int, int]] = {  # states -> torus rows, cols (4 states a node)
    "belief_update_us_1200": (15, 20),
    "belief_update_us_12000": (50, 60),
    "belief_update_us_120000": (150, 200),
}
TARGET_US: dict[str, float] = {
    "belief_update_us_1200": 30.0,
    "belief_update_us_12000": 150.0,
    "belief_update_us_120000": 2000.0,
}


def torus_layout(
    rows: int, cols: int, rng: np.random.Generator, drop: float = 0.1
) -> tuple[np.ndarray, np.ndarray]:
    """Wrapping grid with a fraction ``drop`` of its edges removed (both ways)."""
    r, c = np.divmod(np.arange(rows * cols), cols)
    nodes_xy = np.stack([c, r], axis=1).astype(np.float64)
    nb = np.stack(
        [
            r * cols + (c + 1) % cols,  # east
            ((r + 1) % rows) * cols + c,  # north
            r * cols + (c - 1) % cols,  # west
            ((r - 1) % rows) * cols + c,  # south
        ],
        axis=1,
    )
    for heading in (0, 1):  # drop east/north edges and their reverse west/south
        cut = rng.random(rows * cols) < drop
        other = nb[cut, heading]
        nb[cut, heading] = -1
        nb[other, heading + 2] = -1
    return nodes_xy, nb


def time_updates(rows: int, cols: int, n_updates: int, seed: int = 0) -> float:
    """Median microseconds of one predict+correct on a ``rows x cols`` torus."""
    rng = np.random.default_rng(seed)
    xy, nb = torus_layout(rows, cols, rng)
    model = TopologicalModel(xy, nb)
    sensors = ObservationModel.from_table1()
    expected = model.expected_features(neighbor_features(nb))
    expected_codes = sensors.expected_codes(expected)
    forward = model.transition("forward")
    true_states = rng.integers(0, model.n_states, size=n_updates)
    observation_codes = [
        int(encode_features(sensors.sample(expected[s], rng))) for s in true_states
    ]
    belief = uniform(model.n_states)
    timings = np.empty(n_updates)
    for k, code in enumerate(observation_codes):
        start = time.perf_counter()
        likelihood = sensors.likelihood_coded(code, expected_codes)
        belief, _ = update_or_reset(belief, forward, likelihood)
        timings[k] = time.perf_counter() - start
    return float(np.median(timings) * 1e6)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--updates", type=int, default=2000, help="updates per size")
    args = parser.parse_args(argv)
    results: dict[str, float] = {}
    for name, (rows, cols) in SIZES.items():
        n = args.updates if rows * cols < 10_000 else max(args.updates // 10, 50)
        results[name] = round(time_updates(rows, cols, n), 2)
    if args.json:
        print(json.dumps(results))
        return
    print(f"{'states':>8}  {'median us':>10}  {'target us':>10}")
    for name, value in results.items():
        states = name.rsplit("_", 1)[1]
        print(f"{states:>8}  {value:>10.1f}  {TARGET_US[name]:>10.0f}")


if __name__ == "__main__":
    main()
