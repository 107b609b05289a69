"""``pavlov experiment teach --capture-seeds N``: the experiment on several capture draws and
their summary (:mod:`core.experiments.teach_draws`)."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import pytest

from core.experiments.args import MAX_SEED
from core.experiments.teach_draws import summarise_draws
from server.cli import main

PAPER_PLAN = Path(__file__).resolve().parents[1] / "docs/results/teach/paper_map/map.json"


def _draw(seed: int, per_seed: dict[str, list[float]], planner: float) -> dict:
    """A ``results.json`` of one draw, with only what the summary reads."""
    return {
        "seed": seed,
        "seeds": 2,
        "params": {"epochs": 50},
        "feasible_per_pose_mean": 2.0 + seed,
        "poses_without_feasible_view": 10 * seed,
        "posediff": {"false_feasibility_rate": 0.01 * seed, "without_line_of_sight_rate": 0.02},
        "tasks": {
            "A": {
                "planner_success": planner,
                "untrained_success": 0.5,
                "policies": {
                    pol: {
                        "success_rate": sum(s) / len(s),
                        "success_rate_per_seed": s,
                        "epochs_to_90_mean_curve": 10 + seed,
                        "epochs_to_90_per_seed": [seed, None],
                        "teacher_signals": 100 * (seed + 1),
                    }
                    for pol, s in per_seed.items()
                },
            }
        },
    }


def test_the_summary_pools_the_draws_by_hand() -> None:
    draws = [
        _draw(3, {"rejection": [1.0, 0.9], "greedy": [0.96, 0.94]}, 1.0),
        _draw(4, {"rejection": [0.7, 0.5], "greedy": [0.95, 0.25]}, 0.8),
        _draw(5, {"rejection": [0.8, 0.8], "greedy": [0.5, 0.5]}, 0.6),
    ]
    s = summarise_draws(draws)
    assert s["capture_seeds"] == [3, 4, 5] and s["seeds"] == 2
    a = s["tasks"]["A"]
    rej, gre = a["policies"]["rejection"], a["policies"]["greedy"]
    assert rej["success_rate_per_draw"] == pytest.approx([0.95, 0.6, 0.8])
    assert rej["success_rate"] == pytest.approx(0.95 / 3 + 0.2 + 0.8 / 3)
    mean = (0.95 + 0.6 + 0.8) / 3  # the standard error of the draws' means, n - 1 = 2
    sd = math.sqrt(((0.95 - mean) ** 2 + (0.6 - mean) ** 2 + (0.8 - mean) ** 2) / 2)
    assert rej["success_rate_stderr"] == pytest.approx(sd / math.sqrt(3))
    assert (rej["runs_at_target"], rej["runs"]) == (1, 6)  # 1.0 only; 0.9 falls short
    assert (gre["runs_at_target"], gre["runs"]) == (2, 6)  # 0.96 and 0.95: 0.95 counts
    assert rej["epochs_to_90_per_draw"] == [13, 14, 15]
    assert rej["first_epoch_at_90_mean"] == pytest.approx((3 + 4 + 5 + 3 * 51) / 6)
    assert rej["runs_never_at_90"] == 3
    assert rej["teacher_signals"] == pytest.approx(500.0)
    assert a["success_rate"] == rej["success_rate"]  # the first policy, as in one draw
    assert a["planner_success_per_draw"] == [1.0, 0.8, 0.6]
    assert a["planner_success"] == pytest.approx(0.8)
    assert [d["poses_without_feasible_view"] for d in s["draws"]] == [30, 40, 50]
    assert [d["false_feasibility_rate"] for d in s["draws"]] == [0.03, 0.04, 0.05]
    assert [d["without_line_of_sight_rate"] for d in s["draws"]] == [0.02] * 3


def test_one_draw_has_no_standard_error() -> None:
    s = summarise_draws([_draw(0, {"rejection": [0.5, 1.0]}, 1.0)])
    assert s["tasks"]["A"]["policies"]["rejection"]["success_rate_stderr"] is None


def test_draws_that_were_run_differently_do_not_pool() -> None:
    one = _draw(0, {"rejection": [0.5, 1.0]}, 1.0)
    other = _draw(1, {"rejection": [0.5, 1.0], "greedy": [0.5, 1.0]}, 1.0)
    with pytest.raises(ValueError, match="capture seed 1 was run with other tasks, policies"):
        summarise_draws([one, other])
    longer = _draw(2, {"rejection": [0.5, 1.0]}, 1.0)
    longer["params"] = {"epochs": 100}
    with pytest.raises(ValueError, match="capture seed 2 .* learning seeds or parameters"):
        summarise_draws([one, longer])
    with pytest.raises(ValueError, match="no capture draws"):
        summarise_draws([])


@pytest.mark.slow
def test_two_capture_draws_are_run_and_summarised(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Two draws of the paper-like floor with 10 views: each draw's folder holds what a run
    with that ``--seed`` alone writes, and the summary pools exactly those."""
    argv = ["experiment", "teach", "--map", str(PAPER_PLAN), "--views", "10", "--no-ahead",
            "--quick", "--steps", "50", "--policy", "rejection", "--workers", "1"]  # fmt: skip
    assert main([*argv, "--seed", "1", "--capture-seeds", "2", "--out", str(tmp_path)]) == 0
    assert "capture seed 2 (2 of 2)" in capsys.readouterr().err
    summary = json.loads((tmp_path / "results.json").read_text())
    draws = [json.loads((tmp_path / f"capture_seed_{s}" / "results.json").read_text())
             for s in (1, 2)]  # fmt: skip
    assert [d["seed"] for d in draws] == summary["capture_seeds"] == [1, 2]
    assert draws[0]["posediff"] != draws[1]["posediff"]  # other headings, other estimates
    assert all(d["params"]["steps"] == 50 and d["params"]["epochs"] == 10 for d in draws)
    assert (
        "learning: epochs=10, steps=50" in (tmp_path / "capture_seed_1" / "report.md").read_text()
    )
    for task, entry in summary["tasks"].items():
        per_draw = [d["tasks"][task]["policies"]["rejection"]["success_rate"] for d in draws]
        assert entry["policies"]["rejection"]["success_rate_per_draw"] == per_draw
        assert entry["planner_success_per_draw"] == [d["tasks"][task]["planner_success"]
                                                     for d in draws]  # fmt: skip
    for d in draws:  # where the robots fail: as many starts as the success leaves out
        for task in d["tasks"].values():
            planner_fails = sum(task["planner_failing_starts_by_place"].values())
            assert planner_fails == round((1 - task["planner_success"]) * d["n_capture"])
            r = task["policies"]["rejection"]
            failing = sum(r["failing_starts_by_place"].values())
            assert failing == pytest.approx((1 - r["success_rate"]) * d["n_capture"], abs=0.05)
    assert (tmp_path / "capture_seed_1" / "failures.png").stat().st_size > 10_000
    report = (tmp_path / "report.md").read_text()
    assert re.search(r"^\| 2 \| [0-9.]+ \(\d+\) \| [0-9.]+ / [0-9.]+ \| ", report, re.M), report
    assert "| runs at 0.95 or more | | | " in report
    assert (tmp_path / "draws.png").stat().st_size > 10_000
    # the second draw again, alone, into its folder: every estimate read back, same figures
    again = tmp_path / "capture_seed_2"
    assert main([*argv, "--seed", "2", "--out", str(again)]) == 0
    assert "pose differences ready (0 computed" in capsys.readouterr().err
    rerun = json.loads((again / "results.json").read_text())
    assert rerun["tasks"] == draws[1]["tasks"]


def test_capture_seeds_past_the_largest_seed_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["experiment", "teach", "--seed", str(MAX_SEED), "--capture-seeds", "2",
            "--out", str(tmp_path / "out")]  # fmt: skip
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert f"--seed + N - 1 must be at most {MAX_SEED}" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()  # refused before anything is written
    with pytest.raises(SystemExit):
        main(["experiment", "teach", "--capture-seeds", "0", "--out", str(tmp_path / "out")])
    assert "must be at least 1, got 0" in capsys.readouterr().err
