"""How the *live* robot homes and learns: the teaching controller in the simulation.

Usage::

    python benchmarks/teach_live.py                      # homing, rooms A, B and Lab
    python benchmarks/teach_live.py --rooms Lab --teach-epochs 50 --json

Not a speed figure: a success rate, measured where ``pavlov experiment teach`` cannot look.
The experiment emulates the paper's setting (the robot jumps between grid poses, every
pose's feasible views read from the cache); here the live app's own controller
(:class:`server.teaching.TeachingService` and :class:`server.teach_controller.TeachController`
on a temporary SQLite database) drives the simulated robot: live panoramas at whatever pose
it reached, the scan of all 43 stored views, odometry, bumps. Each trial puts the robot at
a random node outside the destination room with a random heading (fixed seeds) and lets the
controller decide up to ``--decisions`` times at epsilon 0; it succeeds when the robot enters
the room.

- ``homing_planner``: the values of a planner with the map (minus each view's path length
  to the room, read from the hidden poses, as :func:`core.views.training.planner_values`):
  what homing on the live areas reaches with the best values there are. Compare
  ``planner_success`` in ``docs/results/teach/results.json`` (the same values, emulated).
- ``homing_untrained``: the fresh values (+-1e-7), for the floor.
- with ``--teach-epochs E``: ``taught``: first the paper's emulated teacher
  (:class:`core.views.teacher.EmulatedTeacher`) judges every live move for ``E`` epochs of
  ``--epoch-decisions`` decisions, each from a random start, with the exploration decaying
  from 0.99 as in the paper (alpha stays the live app's 0.9); then the same trials as above.

``--slide-steps 0`` drives as the controller did before it slid along what it bumps into
(:mod:`core.views.homing`), ``--track-min-inliers 0`` drops its target whenever one scan
finds it infeasible, as before it kept it with fewer inliers; for comparison.

Each failing trial costs about 40 s on a 2-core machine (150 decisions of scans), so the
defaults take 10-15 minutes for the three rooms.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_teach import _new_database  # noqa: E402  (this folder)

from core.views.capture import lattice_neighbors  # noqa: E402
from core.views.homing import HomingConfig  # noqa: E402
from core.views.teacher import EmulatedTeacher  # noqa: E402
from core.views.training import path_lengths  # noqa: E402
from core.world import load_world  # noqa: E402
from server.live import LiveSession  # noqa: E402
from server.teach_controller import EXTRAS_KEY  # noqa: E402
from server.teaching import TeachConfig, TeachingService  # noqa: E402
from storage.db import transaction  # noqa: E402
from storage.repositories import create_task, ensure_task_values  # noqa: E402

MAX_STEPS_PER_DECISION = 40
"""A trial also ends after this many simulation steps per decision allowed."""


def _place(live: LiveSession, xy: np.ndarray, outside: np.ndarray,
           rng: np.random.Generator) -> None:  # fmt: skip
    """Put the robot at a random node of ``outside`` (indices into the (N, 2) node positions
    ``xy``) with a random heading; its odometry is not told: the controller reads only its
    changes."""
    pose = np.array([*xy[int(rng.choice(outside))], rng.uniform(-np.pi, np.pi)])
    live.call(lambda s: s.sim.teleport(pose))


def _drive(live: LiveSession, teaching: TeachingService, decisions: int, on_decision) -> dict:
    """Step until the controller has made ``decisions`` decisions or ``on_decision(state)``
    says stop; steps, bumps and whether it stopped early."""
    controller = teaching.controller
    assert controller is not None
    seen, steps, bumps = controller.decisions, 0, 0
    while controller.decisions < decisions and steps < decisions * MAX_STEPS_PER_DECISION:
        state = live.step_once()
        steps += 1
        bumps += bool(state.bumpers.any())
        if controller.decisions != seen:
            seen = controller.decisions
            if on_decision(state):
                return {"stopped": True, "steps": steps, "bumps": bumps,
                        "decisions": controller.decisions}  # fmt: skip
    return {"stopped": False, "steps": steps, "bumps": bumps, "decisions": controller.decisions}


def _trials(live, teaching, xy: np.ndarray, outside: np.ndarray, task: str,
            teacher: EmulatedTeacher, starts: int, decisions: int, seed: int) -> dict:  # fmt: skip
    """The greedy controller from ``starts`` random starts among the nodes ``outside`` the
    destination: success rate and details."""
    rng = np.random.default_rng([seed, 99])
    reached, steps, bumps = [], 0, []
    for k in range(starts):
        _place(live, xy, outside, rng)
        teaching.start(task, seed=seed * 1000 + k, epsilon=0.0).result(5.0)
        live.step_once()
        out = _drive(live, teaching, decisions,
                     lambda s: teacher.in_destination(s.true_pose[:2]))  # fmt: skip
        teaching.stop().result(5.0)
        live.step_once()
        reached.append(out["decisions"] if out["stopped"] else None)
        steps += out["steps"]
        bumps.append(out["bumps"])
    hits = [d for d in reached if d is not None]
    return {"success": len(hits) / starts, "starts": starts, "decisions_to_reach": hits,
            "bumps": sum(bumps), "bumps_per_trial": bumps,
            "sim_minutes": steps / live.rate_hz / 60.0}  # fmt: skip


class _Judge:
    """The emulated teacher at the live robot's side: after every decision that ends a move
    towards a target, the signal for that move (from the pose of the decision before)."""

    def __init__(self, teaching: TeachingService, task: str, teacher: EmulatedTeacher,
                 pose: np.ndarray) -> None:  # fmt: skip
        self.teaching, self.task, self.teacher = teaching, task, teacher
        self.pose, self.target = pose.copy(), None
        self.signals = 0

    def __call__(self, state) -> bool:
        if self.target is not None:
            r = self.teacher.signal(self.pose[:2], state.true_pose[:2])
            if r >= 0:
                self.teaching.reward(self.task, r)
            else:
                self.teaching.punish(self.task, -r)
            self.signals += 1
        self.pose = state.true_pose.copy()
        self.target = state.extras.get(EXTRAS_KEY, {}).get("target")
        return False  # never stops the epoch


def _teach(live, teaching, xy: np.ndarray, outside: np.ndarray, task: str,
           teacher: EmulatedTeacher, epochs: int, decisions: int, seed: int) -> dict:  # fmt: skip
    """The emulated teacher judges every move of ``epochs`` exploring epochs, each from a
    random node ``outside`` the destination."""
    rng = np.random.default_rng([seed, 7])
    signals, steps = 0, 0
    for epoch in range(epochs):
        _place(live, xy, outside, rng)
        epsilon = teaching.config.epsilon * teaching.config.decay**epoch
        teaching.start(task, seed=seed * 100_000 + epoch, epsilon=epsilon).result(5.0)
        live.step_once()
        judge = _Judge(teaching, task, teacher, live.snapshot().true_pose)
        steps += _drive(live, teaching, decisions, judge)["steps"]
        signals += judge.signals
        teaching.stop().result(5.0)
        live.step_once()
    return {"epochs": epochs, "signals": signals, "sim_minutes": steps / live.rate_hz / 60.0}


def run(rooms: list[str], starts: int, decisions: int, teach_epochs: int,
        epoch_decisions: int, seed: int, config: TeachConfig | None = None) -> dict:  # fmt: skip
    """All figures, as a dict: per room, the homing trials (and the taught ones), with the
    live app's controller (``config``: its :class:`TeachConfig`, the app's by default)."""
    world = load_world()
    xy = np.asarray(world.nodes.xy, dtype=np.float64)
    neighbors = lattice_neighbors(world, xy)
    config = config or TeachConfig()
    out: dict = {"starts": starts, "decisions": decisions, "seed": seed,
                 "slide_steps": config.homing.slide_steps,
                 "track_min_inliers": config.track_min_inliers, "rooms": {}}  # fmt: skip
    for room in rooms:
        teacher = EmulatedTeacher(world, room)
        with tempfile.TemporaryDirectory() as tmp:
            engine, sessions, map_id = _new_database(Path(tmp) / "live.sqlite", world)
            try:
                live = LiveSession(world, seed=seed)
                teaching = TeachingService(sessions, map_id, world, live, config)
                views = teaching.views()
                dest = np.array([world.room_at(p + 1e-6) == room for p in xy])
                outside = np.flatnonzero(~dest)
                at = [int(np.argmin(np.linalg.norm(xy - p[:2], axis=1))) for p in views.poses]
                planner = -path_lengths(xy, neighbors, dest)[at]
                start = time.perf_counter()
                res: dict = {"views_in_room": int(dest[at].sum())}
                with transaction(sessions) as session:  # diagnosis only: hidden poses
                    row = create_task(session=session, name=f"{room} planner")
                    ensure_task_values(session=session, task_id=row.id,
                                       view_ids=views.ids.tolist(), initial=planner)  # fmt: skip
                teaching.create_task(f"{room} untrained")
                for kind in ("planner", "untrained"):
                    res[f"homing_{kind}"] = _trials(live, teaching, xy, outside,
                                                    f"{room} {kind}", teacher, starts,
                                                    decisions, seed)  # fmt: skip
                if teach_epochs > 0:
                    task = teaching.create_task(f"{room} taught")
                    res["teaching"] = _teach(live, teaching, xy, outside, task.name, teacher,
                                             teach_epochs, epoch_decisions, seed)  # fmt: skip
                    res["taught"] = _trials(live, teaching, xy, outside, task.name, teacher,
                                            starts, decisions, seed)  # fmt: skip
                res["wall_s"] = time.perf_counter() - start
            finally:
                engine.dispose()
        out["rooms"][room] = res
        print(f"{room}: {json.dumps(res)}", file=sys.stderr, flush=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--rooms", default="A,B,Lab", help="comma-separated destination rooms")
    ap.add_argument("--starts", type=int, default=8, help="trials per room and values")
    ap.add_argument("--decisions", type=int, default=150, help="decisions allowed per trial")
    ap.add_argument(
        "--teach-epochs",
        type=int,
        default=0,
        help="epochs of the emulated teacher before the taught trials (0: none)",
    )
    ap.add_argument("--epoch-decisions", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--slide-steps",
        type=int,
        default=HomingConfig.slide_steps,
        help="steps along an obstacle after a bump (0: only back off, as before)",
    )
    ap.add_argument(
        "--track-min-inliers",
        type=int,
        default=TeachConfig.track_min_inliers,
        help="inliers that keep the target feasible (0: no hysteresis, as before)",
    )
    args = ap.parse_args()
    config = TeachConfig(
        homing=HomingConfig(slide_steps=args.slide_steps), track_min_inliers=args.track_min_inliers
    )
    with contextlib.redirect_stdout(sys.stderr):  # keep stdout for the figures
        res = run(args.rooms.split(","), args.starts, args.decisions, args.teach_epochs,
                  args.epoch_decisions, args.seed, config)  # fmt: skip
    if args.json:
        print(json.dumps(res))
        return
    for room, r in res["rooms"].items():
        for key in ("homing_planner", "homing_untrained", "taught"):
            if key in r:
                print(f"{room:4s} {key:17s} success {r[key]['success']:.3f} "
                      f"({len(r[key]['decisions_to_reach'])}/{r[key]['starts']}), "
                      f"bumps {r[key]['bumps']}")  # fmt: skip


if __name__ == "__main__":
    main()
