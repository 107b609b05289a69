"""Live-teaching benchmark: from a Reward click to the recoloured squares being sent.

Usage::

    python benchmarks/bench_teach.py          # readable table
    python benchmarks/bench_teach.py --json   # one JSON object

Sets up what the app runs -- a SQLite database, the teaching service with the built-in
map's 43 stored views, the viser scene with its Teach folder -- with the live session not
started, the robot standing on a stored view and the teaching controller having made one
decision (so a reward updates real active fields). Then it presses Reward ``--repeats``
times. ``reward_to_scene_ms`` is the time from the button's callback to the end of the
``server.atomic()`` block that assigns the new square colours (the TD step, the one
transaction that writes values and event, and the recolouring); the median and the 90th
percentile are printed. ``view_database_build_s`` is the first start's view database: the
capture, the layout with its views ahead (most of it: their pose differences), the storing
and the features; ``view_database_rebuild_s`` is a second new database in the same process,
whose layout comes from the process's memo (:func:`server.teaching.view_layout`) -- what
every further app of a test run pays. Their difference is about the layout's time.

``teach_step_ms_*``: the simulation step's duration while the controller teaches, stepped at
the session's rate (10 Hz) for ``paced_steps`` steps, with the scans beside the simulation
(the default) and, for ``teach_step_ms_max_inline``, inside the step (``scan_lag_s=0``).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from sqlalchemy import Engine
from sqlalchemy.orm import Session, sessionmaker

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from core.world import load_world  # noqa: E402
from core.world.model import World  # noqa: E402
from server.live import LiveSession  # noqa: E402
from server.scene import SceneAdapter  # noqa: E402
from server.teach_controller import lag_steps  # noqa: E402
from server.teaching import TeachingService  # noqa: E402
from storage.db import make_engine, session_factory, transaction  # noqa: E402
from storage.migrate import upgrade  # noqa: E402
from storage.repositories import get_or_create_map  # noqa: E402


def _paced_steps(live: LiveSession, teaching: TeachingService, steps: int) -> list[float]:
    """Teach "Room A" for ``steps`` steps paced at the session's rate, as the simulation
    thread does; each step's duration (ms)."""
    teaching.start("Room A").result(5.0)
    period = 1.0 / live.rate_hz
    durations = []
    for _ in range(steps):
        start = time.perf_counter()
        live.step_once()
        durations.append(1000.0 * (time.perf_counter() - start))
        time.sleep(max(0.0, period - (time.perf_counter() - start)))
    return durations


def _new_database(path: Path, world: World) -> tuple[Engine, sessionmaker[Session], int]:
    """A migrated SQLite database at ``path`` with the map's row: (engine, sessions, map id)."""
    engine = make_engine(f"sqlite:///{path}")
    upgrade(engine)
    sessions = session_factory(engine)
    with transaction(sessions) as session:
        map_id = get_or_create_map(session=session, name=world.name,
                                   map_json=world.source_json).id  # fmt: skip
    return engine, sessions, map_id


def _build_seconds(teaching: TeachingService) -> float:
    start = time.perf_counter()
    teaching.views()
    return time.perf_counter() - start


def run(repeats: int, steps: int = 100) -> dict[str, float | int]:
    """All figures, as a dict."""
    world = load_world()
    with tempfile.TemporaryDirectory() as tmp:
        engine, sessions, map_id = _new_database(Path(tmp) / "bench.sqlite", world)
        live = LiveSession(world, seed=0)
        teaching = TeachingService(sessions, map_id, world, live)
        build_s = _build_seconds(teaching)
        views = teaching.views()
        again, again_sessions, again_map = _new_database(Path(tmp) / "again.sqlite", world)
        try:
            rebuild_s = _build_seconds(TeachingService(again_sessions, again_map, world))
        finally:
            again.dispose()
        try:
            with SceneAdapter(live, port=0, teaching=teaching) as scene:
                panel = scene.wait_teach()
                assert panel is not None
                panel.new_task.value = "Room A"
                panel.create.value = True
                pose = views.poses[0].copy()
                live.call(lambda s: setattr(s.sim, "true_pose", pose))
                teaching.start("Room A").result(5.0)
                for _ in range(lag_steps(teaching.config.scan_lag_s, live.rate_hz) + 1):
                    live.step_once()  # one decision: the active fields of a real scan
                times = []
                for _ in range(repeats):
                    panel.reward.value = True
                    assert panel.last_reward_to_scene_ms is not None
                    times.append(panel.last_reward_to_scene_ms)
                active = len(teaching.active_fields()[0])
                background = _paced_steps(live, teaching, steps)
                teaching.config = replace(teaching.config, scan_lag_s=0.0)
                inline = _paced_steps(live, teaching, steps)
        finally:
            engine.dispose()
    return {
        "teach_step_ms_p50": float(np.median(background)),
        "teach_step_ms_max": float(np.max(background)),
        "teach_step_ms_max_inline": float(np.max(inline)),
        "paced_steps": steps,
        "reward_to_scene_ms": float(np.median(times)),
        "reward_to_scene_ms_p90": float(np.percentile(times, 90)),
        "active_views": active,
        "stored_views": len(views),
        "view_database_build_s": build_s,
        "view_database_rebuild_s": rebuild_s,
        "repeats": repeats,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--repeats", type=int, default=50)
    args = ap.parse_args()
    with contextlib.redirect_stdout(sys.stderr):  # viser's banner: keep stdout for figures
        res = run(args.repeats)
    if args.json:
        print(json.dumps(res))
        return
    for k, v in res.items():
        print(f"{k:28s} {v:.3f}" if isinstance(v, float) else f"{k:28s} {v}")


if __name__ == "__main__":
    main()
