"""``pavlov experiment teach --db URL``: the estimates are computed once and then read back
(those of the stored views and those the layout's views ahead were found by)."""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from sqlalchemy import func, select

from server.cli import main
from storage.db import make_engine, session_factory, transaction
from storage.models import PoseEstimate
from tests.test_views_posediff import _same_estimate

pytestmark = pytest.mark.slow


def test_second_run_reads_every_estimate_from_the_database(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    url = f"sqlite:///{tmp_path / 'teach.sqlite'}"
    argv = ["experiment", "teach", "--db", url, "--quick", "--policy", "rejection"]
    assert main([*argv, "--out", str(tmp_path / "one")]) == 0
    first = capsys.readouterr().err
    computed = int(re.search(r"pose differences ready \((\d+) computed", first).group(1))
    # 328 capture poses x 43 stored views, and the pairs the views ahead were found by
    assert computed > 14104
    engine = make_engine(url)
    with transaction(session_factory(engine)) as session:
        assert session.scalar(select(func.count()).select_from(PoseEstimate)) == computed
    assert main([*argv, "--out", str(tmp_path / "two")]) == 0
    second = capsys.readouterr().err
    assert "pose differences ready (0 computed" in second  # the layout's ones read back too
    one = json.loads((tmp_path / "one" / "results.json").read_text())
    two = json.loads((tmp_path / "two" / "results.json").read_text())
    assert one["posediff"] == two["posediff"]  # the same estimates, read back
    assert one["tasks"]["A"]["policies"] == two["tasks"]["A"]["policies"]
    for task in one["tasks"].values():  # the steadier figure: the last epochs' mean success
        r = task["policies"]["rejection"]
        curve = r["success_per_epoch"]  # --quick: 10 epochs, all of them the last ones
        assert len(curve) == 10
        assert r["success_rate_last_epochs"] == pytest.approx(sum(curve) / 10, abs=1e-12)
        assert r["success_rate_last_epochs"] <= max(curve)
    report = (tmp_path / "one" / "report.md").read_text()
    assert "| mean of the last 10 epochs |" in report
    assert not (tmp_path / "one" / "posediff_cache.npz").exists()
    allow = one["what_the_areas_allow"]
    for name, task in one["tasks"].items():  # no policy and no planner beats the bound
        assert task["policies"]["rejection"]["success_rate"] <= task["reachable"]
        assert task["planner_success"] <= task["reachable"]
        assert task["untrained_success"] <= task["reachable"]
        assert allow["images"]["tasks"][name]["bound"] == task["reachable"]
        assert allow["images"]["tasks"][name]["homing_bound"] == task["reachable_homing"]
        assert task["reachable_homing"] <= task["reachable"]
        # the views ahead let the robot go both ways along the corridors: homing on the image
        # areas reaches the room from 0.83 / 0.82 / 0.92 of the poses (0.41 / 0.28 / 0.32 with
        # the views spread by distance); the random steps where no view is feasible, from all
        assert task["reachable_homing"] >= 0.75, name
        # the ideal areas (line of sight within 8 m) link nearly every pose; with 43 views,
        # 42 of them in doorways and along the corridors (the views ahead), some room poses
        # see no view that leads on (0.948 / 0.933 / 0.985)
        ideal = allow["ideal"]["tasks"][name]["homing_bound"]
        assert ideal >= max(0.93, task["reachable_homing"])
    engine.dispose()


def test_db_without_the_pavlov_command_is_refused(tmp_path: Path) -> None:
    from core.experiments import teach

    with pytest.raises(SystemExit, match="pavlov experiment teach --db"):
        teach.main(["--db", "sqlite://", "--quick", "--out", str(tmp_path)])


@pytest.mark.parametrize("views", ["0", "329"])
def test_a_number_of_views_out_of_range_is_refused(
    tmp_path: Path, views: str, capsys: pytest.CaptureFixture
) -> None:
    from core.experiments import teach

    with pytest.raises(SystemExit) as stopped:
        teach.main(["--views", views, "--quick", "--out", str(tmp_path)])
    assert stopped.value.code == 2  # a usage error, as argparse gives
    expected = (
        f"pavlov experiment teach: error: argument --views: n_views must be in 1..328, got {views}"
    )
    assert expected in capsys.readouterr().err
    assert not (tmp_path / "results.json").exists()


PAPER_PLAN = Path(__file__).resolve().parents[1] / "docs/results/teach/paper_map/map.json"


@pytest.fixture(scope="module")
def paper_plan():
    """The paper-like floor's world, capture grid, 43 views spread without views ahead (no
    pose differences needed) and their line of sight: captured once for the tests that
    teach it with ideal areas."""
    from core.experiments.teach import experiment_views, views_in_sight

    world, capture, views = experiment_views(str(PAPER_PLAN), 0, ahead=False)
    return world, capture, views, views_in_sight(world, capture, views)


def _ideal_areas(plan, radius: float):
    """The view world of ``plan``'s ideal areas: line of sight within ``radius`` metres."""
    from core.experiments.teach import oracle_estimates
    from core.views.training import build_view_world

    world, capture, views, sight = plan
    return build_view_world(capture, views, oracle_estimates(world, capture, views, radius, sight))


def test_worker_processes_compute_the_same_estimates() -> None:
    """Pose differences computed by two worker processes equal those computed here, field by
    field, and land in the cache."""
    import numpy as np

    from core.experiments.teach import experiment_capture
    from core.views.cache import MemoryPoseDiffCache
    from core.views.estimates import CachedEstimates, CaptureEstimates, compute_estimates

    _, capture = experiment_capture(str(PAPER_PLAN), 3)
    rng = np.random.default_rng(0)
    pairs = [(int(s), int(v)) for s, v in rng.integers(len(capture), size=(40, 2))]
    here = CaptureEstimates(capture)
    cache = MemoryPoseDiffCache()
    estimates = CachedEstimates(CaptureEstimates(capture), cache)
    estimates(*pairs[0])  # one already cached: not computed again
    computed = compute_estimates(estimates, pairs, 2, min_parallel=0)
    assert computed == len(set(pairs)) - 1 and estimates.computed == computed + 1
    for s, v in pairs:
        got, want = cache.get(s, v), here(s, v)
        assert got is not None
        assert _same_estimate(got, want), (s, v)
    assert sum(cache.get(s, v).feasible for s, v in pairs) > 0


def _workers(session: int) -> list[str]:
    """The spawned worker processes in session ``session`` (``ps`` lines)."""
    # -ww: without it ps cuts its lines at 80 columns under pytest (where it finds no terminal
    # width), and from a checkout with a longer path "multiprocessing.spawn" fell past the cut
    ps = subprocess.run(["ps", "-ww", "-o", "pid=,args=", "-g", str(session)],
                        capture_output=True, text=True).stdout  # fmt: skip
    return [line for line in ps.splitlines() if "multiprocessing.spawn" in line]


PAVLOV_TEACH = ["-m", "server", "experiment", "teach"]
"""``pavlov experiment teach`` as ``python`` arguments."""


def _start_teach(python_args: list[str], out: Path) -> subprocess.Popen:
    """``python *python_args --quick --workers 2 --out OUT`` (the teaching experiment), in a
    session of its own (so its workers can be found and killed with it)."""
    return subprocess.Popen(
        [sys.executable, *python_args, "--quick", "--workers", "2", "--out", str(out)],
        cwd=Path(__file__).resolve().parents[1], stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True, start_new_session=True,
    )  # fmt: skip


def _kill_session(process: subprocess.Popen) -> None:
    """SIGKILL to ``process``'s session: the process if still running, and any worker it
    left behind."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(process.pid, signal.SIGKILL)
    if process.poll() is None:
        process.wait()


def _wait_for_workers(process: subprocess.Popen, settle: float = 2.0) -> None:
    """Until ``process`` (started with ``start_new_session``) has workers, then ``settle``
    seconds more for them to be at work."""
    deadline = time.monotonic() + 120
    while not _workers(process.pid) and time.monotonic() < deadline and process.poll() is None:
        time.sleep(0.05)
    assert _workers(process.pid), "no worker process started"
    time.sleep(settle)


def test_ctrl_c_stops_the_workers_and_says_so(tmp_path: Path) -> None:
    """Ctrl-C (SIGINT to the process group, as a terminal sends it) while worker processes
    compute the layout's pose differences: ``pavlov`` says it was interrupted, exits 130
    and leaves no worker behind."""
    # ``pavlov`` as ``python -m server`` runs it, with Python's own Ctrl-C handler even where
    # this test was started with SIGINT ignored (a background job of a script).
    pavlov = ("import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
              "from server.cli import main; sys.exit(main())")  # fmt: skip
    process = _start_teach(["-c", pavlov, "experiment", "teach"], tmp_path / "out")
    try:
        _wait_for_workers(process)
        os.killpg(process.pid, signal.SIGINT)
        _, err = process.communicate(timeout=60)
        assert process.returncode == 130, err
        assert err.rstrip().endswith("pavlov: interrupted"), err
        assert "Traceback" not in err, err
        assert not _workers(process.pid)
        assert not (tmp_path / "out" / "results.json").exists()
    finally:
        _kill_session(process)


@pytest.mark.parametrize(
    ("python_args", "settle", "says"),
    [(PAVLOV_TEACH, 0.0, "pavlov"), (PAVLOV_TEACH, 2.0, "pavlov"),
     (["-m", "core.experiments.teach"], 2.0, "teach")],
    ids=["starting", "at work", "the module run directly"],
)  # fmt: skip
def test_sigterm_stops_the_workers_and_says_so(
    tmp_path: Path, python_args: list[str], settle: float, says: str
) -> None:
    """SIGTERM to ``pavlov`` alone (what ``kill PID`` or ``pkill`` sends) as soon as its
    first worker shows (while the capture grid is still being written to it), or once they
    compute the layout's pose differences: it says it was terminated, exits 143 and stops
    its workers. Before, it died at once and left the workers waiting for good; and a
    SIGTERM during the start left a worker's traceback (``pickle data was truncated``). The
    experiment module run as a script does the same (before: it died at once)."""
    process = _start_teach(python_args, tmp_path / "out")
    try:
        _wait_for_workers(process, settle)
        os.kill(process.pid, signal.SIGTERM)  # the parent only: the workers get nothing
        _, err = process.communicate(timeout=60)
        assert process.returncode == 143, err
        assert err.rstrip().endswith(f"{says}: terminated"), err
        assert "Traceback" not in err, err
        deadline = time.monotonic() + 10  # the pool's shutdown has joined them; ps may lag
        while _workers(process.pid) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not _workers(process.pid)
        assert not (tmp_path / "out" / "results.json").exists()
    finally:
        _kill_session(process)


def test_no_worker_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from core.experiments import teach

    with pytest.raises(SystemExit) as stopped:
        teach.main(["--workers", "0", "--quick", "--out", str(tmp_path)])
    assert stopped.value.code == 2
    assert "argument --workers: must be at least 1, got 0" in capsys.readouterr().err


def test_the_paper_plan_is_taught_with_ideal_areas(paper_plan) -> None:
    """On a floor like the paper's Figure 3 (one corridor, rooms A, B and the Lab off it)
    with ideal areas, the paper's learning (epsilon-rejection, its parameters, 50 epochs of
    100 steps) teaches every task from every pose. Over these views (spread, no views
    ahead: no pose differences needed) every task reaches 1.000 on each of 5 seeds with both
    policies, 90% after 1-13 epochs; over the experiment's views too
    (``docs/results/teach/paper_map/oracle/``)."""
    import numpy as np

    from core.experiments.teach import TASKS
    from core.views.teacher import EmulatedTeacher
    from core.views.training import destination_mask, train_task

    world, capture, views, _ = paper_plan
    assert len(capture) == 168 and len(views) == 43
    areas = _ideal_areas(paper_plan, 8.0)
    for task in TASKS:
        teacher = EmulatedTeacher(world, task)
        run = train_task(areas, teacher, np.random.default_rng([0, 7, 0]))
        assert destination_mask(areas, teacher).mean() < 0.4, task  # starts mostly outside
        assert run.success[-1] >= 0.95, (task, run.success[-1])
        assert run.epochs_to_90 is not None and run.epochs_to_90 <= 25, task


def test_the_built_in_map_is_taught_with_ideal_areas_over_its_views() -> None:
    """Over the experiment's 43 views of the built-in map (the views ahead included), ideal
    areas teach every task: each room holds a view besides its doorways. Before room B got
    its centre (session 14), B's only view was its doorway's, seen from the corridor too, and
    these areas taught B to 0.25 / 0.26 of the poses (5 seeds; one run of 10 above 0.51, at
    0.87). Now all 10 runs (5 seeds, both policies) reach 0.997 or more
    (``docs/results/teach/oracle/``).
    The test asks for 8: a layout that moved six corridor views by 1 m (a first form of
    estimator 9) left two runs at 0.28 and 0.52."""
    import numpy as np

    from core.experiments.teach import TASKS, experiment_views, oracle_estimates, views_in_sight
    from core.views.capture import doorway_poses
    from core.views.teacher import EmulatedTeacher
    from core.views.training import build_view_world, train_task

    world, capture, views = experiment_views(None, 0)
    doors = set(doorway_poses(world, capture.poses[:, :2]).tolist())
    inside = {capture.rooms[v] for v in views if v not in doors}
    assert {"A", "B", "Lab"} <= inside
    sight = views_in_sight(world, capture, views)
    areas = build_view_world(capture, views, oracle_estimates(world, capture, views, 8.0, sight))

    def taught(task: str, policy: str, seed: int) -> float:
        rng = np.random.default_rng([0, 7, seed])  # the experiment's learning seeds
        return train_task(areas, EmulatedTeacher(world, task), rng, policy=policy).success[-1]

    for task in TASKS:
        if task != "B":
            for policy in ("rejection", "greedy"):
                assert taught(task, policy, 1) >= 0.95, (task, policy)
    runs = [taught("B", policy, seed) for policy in ("rejection", "greedy") for seed in range(5)]
    assert sum(r >= 0.95 for r in runs) >= 8, runs


def test_episodes_that_end_at_the_goal_leave_the_rooms_inner_views_untaught(paper_plan) -> None:
    """``end_at_goal`` (``--end-at-goal``): entering the destination ends the episode with
    V(s') = 0 and the robot restarts outside, so a field active only inside the destination
    is never updated, while the default (every step inside rewarded) raises it towards
    3 / (1 - gamma). On the paper-like floor, with ideal areas of 5 m (within 8 m every view
    in a room is seen through its door), both teach every room from every pose (seed 0)."""
    import numpy as np

    from core.experiments.teach import TASKS
    from core.views.teacher import EmulatedTeacher
    from core.views.training import destination_mask, train_task
    from core.views.values import init_values

    world, _, views, _ = paper_plan
    areas = _ideal_areas(paper_plan, 5.0)
    fresh = init_values(1, len(views), np.random.default_rng([0, 7, 0]))[0]
    for task in TASKS:
        teacher = EmulatedTeacher(world, task)
        dest = destination_mask(areas, teacher)
        inner = np.flatnonzero(~areas.feasible_mask[~dest].any(axis=0)
                               & areas.feasible_mask[dest].any(axis=0))  # fmt: skip
        assert len(inner) >= 2, task  # the views seen from inside the room only
        ended = train_task(areas, teacher, np.random.default_rng([0, 7, 0]), end_at_goal=True)
        assert np.array_equal(ended.values[inner], fresh[inner]), task
        assert ended.success[-1] >= 0.95, task
        stayed = train_task(areas, teacher, np.random.default_rng([0, 7, 0]))
        assert np.all(stayed.values[inner] > 1.0), task
        assert stayed.success[-1] >= 0.95, task


def test_posediff_quality_counts_the_pairs_behind_walls_and_those_pointing_wrong(paper_plan):
    """The reported false-feasibility figures against a hand count: the hidden poses' own
    estimates (every pair in line of sight feasible, the true bearing) have neither; then
    ``k`` pairs behind walls made feasible count in ``without_line_of_sight_rate`` only, and
    ``m`` in-sight pairs turned round count in ``false_feasibility_rate`` only."""
    from dataclasses import replace

    import numpy as np

    from core.experiments.teach import oracle_estimates, posediff_quality
    from core.views.cache import MemoryPoseDiffCache

    world, capture, views, sight = paper_plan
    estimate = oracle_estimates(world, capture, views, 1e3, sight)
    cache = MemoryPoseDiffCache()
    for s in range(len(capture)):
        for v, ci in enumerate(views):
            cache.put(s, int(ci), estimate(s, v))
    clean = posediff_quality(capture, views, cache, sight)
    assert clean["feasible_pairs"] == int(sight.sum())
    assert clean["false_feasibility_rate"] == 0.0
    assert clean["without_line_of_sight_rate"] == 0.0
    assert "without_line_of_sight_rate" not in posediff_quality(capture, views, cache)

    hidden = np.argwhere(~sight)[:: max(1, int((~sight).sum()) // 40)][:40]
    for s, v in hidden:  # behind a wall, pointing the true way: aliases through walls
        cache.put(int(s), int(views[v]), replace(estimate(s, v), feasible=True))
    xy = capture.poses[:, :2]
    far = [(s, v) for s, v in np.argwhere(sight) if np.hypot(*(xy[views[v]] - xy[s])) > 1.0][:25]
    for s, v in far:  # in sight, the direction turned round
        est = estimate(s, v)
        cache.put(int(s), int(views[v]), replace(est, direction=est.direction + np.pi))
    q = posediff_quality(capture, views, cache, sight)
    feasible = int(sight.sum()) + len(hidden)
    assert len(hidden) == 40 and len(far) == 25
    assert q["feasible_pairs"] == feasible
    assert q["without_line_of_sight_rate"] == pytest.approx(40 / feasible)
    assert q["false_feasibility_rate"] == pytest.approx(25 / feasible)
