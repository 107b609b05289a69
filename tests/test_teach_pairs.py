"""``pavlov experiment teach_pairs``: the pair table's rows and the figures drawn from it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from core.experiments import teach_pairs as tp
from core.experiments.teach import experiment_views
from core.views.posediff import ESTIMATOR_VERSION, pose_difference


@pytest.fixture(scope="module")
def setup():
    """The built-in map's capture grid and 43 views spread by travel distance, without the
    views ahead: those are chosen for the image areas and leave the rooms few views, so that
    perfect perception within 8 m reaches A from 0.948 of the poses only (what these tests
    pin is what perfect perception teaches where the views are spread)."""
    return experiment_views(None, 0, ahead=False)


def _ideal_table(world, capture) -> dict[str, np.ndarray]:
    """A pair table as perfect perception within 8 m would fill it."""
    truth = tp._truth(world, capture)
    n = len(capture)
    ok = truth["sight"] & (truth["dist"] <= 8.0)
    table = {name: np.full((n, n), np.nan) for name in tp.FIELDS}
    table["feasible"] = table["feat_feasible"] = ok.astype(float)
    table["at_view"] = (truth["dist"] < 0.5).astype(float)
    table["direction"] = table["feat_direction"] = truth["direction"]
    table["feat_rotation"] = truth["rotation"]
    table["col_geometric"] = table["col_agreeing"] = np.zeros((n, n))
    for name in ("feasible", "at_view", "feat_feasible"):
        np.fill_diagonal(table[name], 1.0)
    return table


def test_the_figures_of_perfect_perception(setup) -> None:
    world, capture, views = setup
    res = tp.summarise(world, capture, _ideal_table(world, capture), views)
    for band in res["recall_in_line_of_sight"].values():
        assert band["feasible"] == 1.0 and band["pairs"] > 0
    assert res["feasible_without_line_of_sight"] == 0.0
    assert res["feasible_more_than_45_deg_off"] == 0.0
    door = res["door_links"]
    assert door["pairs"] > 100 and door["feasible"] == door["right_features"] == door["pairs"]
    assert door["right_columns"] == 0 and door["columns_geometric_median_when_right"] is None
    for name in ("every_pose_a_view", "perfect_reliability_test"):
        for task in res[name].values():
            assert task["bound"] == 1.0, name
    # Here every pair in line of sight has a right estimate, at any distance: the areas are
    # line of sight without the teaching experiment's 8 m limit. Teaching them stays within
    # the bound and reaches the destination from nearly every pose on every seed (A 1.00 on
    # all three; before the trip memory and the new layout of views, 0.89, 0.54 and 0.54).
    for name, task in res["perfect_reliability_test"].items():
        runs = task["taught_success_per_seed"]
        assert len(runs) == tp.TAUGHT_SEEDS and max(runs) <= task["bound"]
        assert min(runs) >= 0.95, name
    by_route = res["routes"]
    assert by_route["columns"]["pairs"] == by_route["consensus"]["pairs"] == 0
    features = by_route["features"]
    moving = (tp._truth(world, capture)["dist"] >= 0.5).sum()  # off the diagonal, not at a view
    assert features["pairs"] == features["right"] > 0
    assert features["pairs"] == res["feasible_pairs"] - (res["pairs"] - moving)
    assert features["without_line_of_sight"] == features["more_than_45_deg_off"] == 0
    for pairs in res["rotation"].values():
        assert pairs["pairs"] > 100 and pairs["features_rotation_right"] == 1.0
        assert pairs["features_direction_right_where_rotation_right"] == 1.0
        assert pairs["columns_rotation_right"] == 0.0  # the ideal table has no column estimate


def test_areas_limited_to_8_m_are_taught_as_the_oracle_areas_are(setup) -> None:
    """The same perfect perception with no estimate beyond 8 m: the areas are those of
    ``pavlov experiment teach --areas oracle``, and teaching them reaches its figures."""
    world, capture, views = setup
    table = _ideal_table(world, capture)
    far = tp._truth(world, capture)["dist"] > 8.0
    table["feat_direction"] = np.where(far, np.nan, table["feat_direction"])
    res = tp.summarise(world, capture, table, views)
    for name, task in res["perfect_reliability_test"].items():
        assert min(task["taught_success_per_seed"]) >= 0.95, name


def test_rows_hold_the_estimate_used_and_the_features_alone(setup) -> None:
    world, capture, _ = setup
    tp._setup_worker(None, 0)
    feats = tp._WORKER["features"]
    s = 40
    row = tp._rows([s])[s]
    assert np.isnan(row[:, s]).all()  # the diagonal is filled by pair_table
    k = {name: i for i, name in enumerate(tp.FIELDS)}
    for v in (0, 41, 120, 300):
        used = pose_difference(feats[v], feats[s])
        alone = pose_difference(feats[v], feats[s], column_check=False)
        assert row[k["feasible"], v] == used.feasible
        assert row[k["feat_feasible"], v] == alone.feasible
        assert row[k["feat_rotation"], v] == pytest.approx(alone.rotation)
        assert np.isnan(row[k["direction"], v]) == np.isnan(used.direction)
    used_all, alone_all = np.nansum(row[k["feasible"]]), np.nansum(row[k["feat_feasible"]])
    assert used_all >= alone_all and used_all > 0  # the columns only add


def test_a_cached_table_is_read_back_and_reported(setup, tmp_path: Path, capsys) -> None:
    world, capture, _ = setup
    key = f"0:{len(capture)}:{ESTIMATOR_VERSION}:{world.name}"
    np.savez_compressed(tmp_path / "pairs.npz", key=np.array(key), **_ideal_table(world, capture))
    assert tp.main(["--out", str(tmp_path)]) == 0
    assert "(0 computed)" in capsys.readouterr().err
    res = json.loads((tmp_path / "results.json").read_text())
    assert res["feasible_without_line_of_sight"] == 0.0
    assert res["estimator_version"] == ESTIMATOR_VERSION
    assert "| every_pose_a_view | 1.000 |" in (tmp_path / "report.md").read_text()


def test_bad_worker_counts_are_refused(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as stopped:
        tp.main(["--workers", "0", "--out", str(tmp_path)])
    assert stopped.value.code == 2
    assert "argument --workers: must be at least 1, got 0" in capsys.readouterr().err


def test_each_feasible_pair_is_put_down_to_what_made_it_feasible() -> None:
    nan = np.nan
    table = {
        # pairs (0, 1): the features; (0, 2): the columns alone; (1, 0): the agreement (too
        # few columns alone); (1, 2): infeasible, though its columns pass; (2, 0): infeasible;
        # (2, 1): the agreement (its columns conflict)
        "feasible": np.array([[1, 1, 1], [1, 1, 0], [0, 1, 1]], float),
        "feat_feasible": np.array([[1, 1, 0], [0, 1, 0], [0, 0, 1]], float),
        "col_agreeing": np.array([[nan, 90, 90], [10, nan, 90], [90, 90, nan]]),
        "col_geometric": np.array([[nan, 300, 300], [100, nan, 300], [300, 300, nan]]),
        "col_conflicting": np.array([[nan, 0, 0], [0, nan, 0], [0, 99, nan]]),
    }
    got = tp.routes(table)
    # the diagonal holds feat_feasible 1: the robot at its own view counts as the features'
    assert got.tolist() == [[0, 0, 1], [2, 0, -1], [-1, 2, 0]]
    assert tp.ROUTES[1] == "columns" and tp.ROUTES[2] == "consensus"
