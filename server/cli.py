"""The ``pavlov`` command: serve the live app, migrate, collect examples, run experiments.

Every subcommand reports a bad map, an unreachable database or a missing file as
one line on stderr (``pavlov: ...``) and exits with status 2.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

# One BLAS thread, set before numpy loads it: the simulation thread's feature matching is a
# matrix product, and a second BLAS thread waiting for a busy core makes it far slower.
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from sqlalchemy import Engine  # noqa: E402
from sqlalchemy.orm import Session  # noqa: E402

from core.experiments import args as arg_types  # noqa: E402
from core.experiments.signals import EXIT_TERMINATED, Terminated, sigterm_unwinds  # noqa: E402
from core.labels import DIRECTIONS, FEATURES  # noqa: E402
from core.world import MapError, load_world  # noqa: E402
from core.world.model import World  # noqa: E402
from storage.db import (  # noqa: E402
    DatabaseUnavailable,
    check_connection,
    checked_url,
    make_engine,
    redacted,
    session_factory,
    transaction,
)
from storage.repositories import (  # noqa: E402
    add_camera_example,
    add_grid_example,
    get_or_create_map,
)

EXIT_USAGE = 2
"""Exit status for bad input: a bad map, an unreachable database, an unknown experiment."""
EXIT_INTERRUPTED = 130
"""Exit status after Ctrl-C (128 + SIGINT, as a shell reports it)."""


class CliError(Exception):
    """A problem to report as one line on stderr, exiting with status 2."""


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``pavlov`` with ``argv`` (default: ``sys.argv[1:]``); return the exit status."""
    parser = _parser()
    args = parser.parse_args(argv)
    if not hasattr(args, "run"):
        parser.print_help(sys.stderr)
        return EXIT_USAGE
    try:
        return int(args.run(args) or 0)
    except CliError as error:
        print(f"pavlov: {error}", file=sys.stderr)
    except DatabaseUnavailable as error:
        print(f"pavlov: cannot reach database {error.url}: {error.reason}", file=sys.stderr)
    except MapError as error:
        print(f"pavlov: map {getattr(args, 'map', None) or 'builtin'}: {error}", file=sys.stderr)
    except FileNotFoundError as error:
        print(f"pavlov: no such file: {error.filename or error}", file=sys.stderr)
    except KeyboardInterrupt:  # Ctrl-C in a long experiment: one line, not a traceback
        print("pavlov: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Terminated:
        print("pavlov: terminated", file=sys.stderr)
        return EXIT_TERMINATED
    return EXIT_USAGE


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="pavlov", description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(title="commands", metavar="COMMAND")

    def command(name: str, run: Callable[[argparse.Namespace], int], help: str):
        sub = commands.add_parser(name, help=help, description=help)
        sub.set_defaults(run=run)
        return sub

    serve = command("serve", _serve, "serve the live robot, its API and the teacher's scene")
    serve.add_argument("--host", default="127.0.0.1", help="bind address (default: loopback)")
    serve.add_argument("--port", type=_port, default=8000)
    _add_db(serve)
    _add_map(serve)
    serve.add_argument("--seed", type=arg_types.seed, default=0)
    serve.add_argument("--rate", type=_rate, default=10.0,
                       help="simulation steps per second (0.5 to 50)")  # fmt: skip
    serve.add_argument(
        "--scene-fps",
        type=_scene_fps,
        default=10.0,
        help="the most scene frames a second sent to the browser (fewer for a browser "
        "without a GPU; the simulation keeps its rate)",
    )
    serve.add_argument("--no-viser", action="store_true", help="the API alone, without the scene")

    db = commands.add_parser("db", help="database maintenance")
    db_commands = db.add_subparsers(title="db commands", metavar="DB_COMMAND", required=True)
    upgrade = db_commands.add_parser("upgrade", help="run the migrations up to the newest")
    upgrade.set_defaults(run=_db_upgrade)
    _add_db(upgrade)

    collect = command("collect", _collect, "wander and store N grid or camera examples")
    collect.add_argument("--n", type=int, required=True, help="how many examples to store")
    collect.add_argument("--labeller", choices=("oracle", "none"), required=True)
    collect.add_argument("--kind", choices=("grids", "camera"), default="grids")
    _add_db(collect)
    _add_map(collect)
    collect.add_argument("--seed", type=arg_types.seed, default=0)
    collect.add_argument("--every", type=int, default=10, help="steps between examples")

    sim = command("sim", _sim, "run the simulator headless and write a snapshot report")
    _add_map(sim)
    sim.add_argument("--seed", type=arg_types.seed, default=0)
    sim.add_argument("--steps", type=arg_types.positive_int, default=200)
    sim.add_argument("--out", type=Path, required=True, help="output directory")

    experiment = command("experiment", _experiment, "run core.experiments.NAME.main(ARGS)")
    experiment.add_argument("name")
    experiment.add_argument("args", nargs=argparse.REMAINDER)
    return parser


def _add_db(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--db", metavar="URL", type=_db_url,
                        help="SQLAlchemy URL (default: SQLite in user data)")  # fmt: skip


def _db_url(text: str) -> str:
    """``--db``: a URL SQLAlchemy can parse and has a dialect for (nothing connects yet)."""
    try:
        checked_url(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None
    return text


def _port(text: str) -> int:
    """``--port``: a TCP port, 1 to 65535."""
    port = arg_types.whole_number(text)
    if not 1 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"must be from 1 to 65535, got {port}")
    return port


def _number(text: str) -> float:
    """A command-line number, or the error argparse reports."""
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None


def _rate(text: str) -> float:
    """``--rate``: steps per second in the live session's range."""
    from server.live import checked_rate

    try:
        return checked_rate(_number(text))
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def _scene_fps(text: str) -> float:
    """``--scene-fps``: frames a second, more than 0 and at most ``MAX_SCENE_FPS``."""
    from server.settings import MAX_SCENE_FPS, valid_scene_fps

    fps = _number(text)
    if not valid_scene_fps(fps):
        raise argparse.ArgumentTypeError(
            f"must be more than 0 and at most {MAX_SCENE_FPS:g}, got {text}"
        )
    return fps


def _add_map(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--map", metavar="FILE", help="map file (default: the built-in office)")


def _world(args: argparse.Namespace) -> World:
    return load_world(args.map)


def _checked_engine(url: str | None) -> Engine:
    """An engine whose database answers (DatabaseUnavailable otherwise; a URL that is not
    one is a CliError)."""
    if url is not None:
        try:
            checked_url(url)
        except ValueError as error:
            raise CliError(f"--db: {error}") from None
    engine = make_engine(url)
    try:
        check_connection(engine)
    except DatabaseUnavailable:
        engine.dispose()
        raise
    return engine


# ---------------------------------------------------------------- serve / db


def _log_to_stderr() -> None:
    """Show the app's own progress (``server.*`` loggers, INFO and up) on stderr as
    ``pavlov: ...`` lines: the view database's first build, jobs, the live session's
    errors. uvicorn configures only its own loggers, and Python's last-resort handler shows
    warnings alone, so without this a first start is silent for its 10 s of layout."""
    import logging

    logger = logging.getLogger("server")
    if any(getattr(h, "_pavlov", False) for h in logger.handlers):
        return
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("pavlov: %(message)s"))
    handler._pavlov = True  # type: ignore[attr-defined]  # added once per process
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    logger.propagate = False


def _serve(args: argparse.Namespace) -> int:
    import uvicorn

    from server.app import create_app
    from server.settings import Settings

    _world(args)  # a bad map fails here, before anything starts
    _checked_engine(args.db).dispose()  # so does a database that cannot be reached
    _check_listen(args.host, args.port)  # and an address in use, or not of this machine
    settings = Settings(host=args.host, port=args.port, db_url=args.db, map_path=args.map,
                        seed=args.seed, rate_hz=args.rate, scene_fps=args.scene_fps,
                        viser=not args.no_viser)  # fmt: skip
    _log_to_stderr()
    app = create_app(settings)
    base = f"http://{args.host}:{args.port}"
    print(f"pavlov: serving on {base}/ (dashboards: {base}/teach, {base}/training; API: "
          f"{base}/docs)", file=sys.stderr)  # fmt: skip
    uvicorn.run(app, host=args.host, port=args.port, timeout_graceful_shutdown=3)
    return 0


def _check_listen(host: str, port: int) -> None:
    """Raise a :class:`CliError` where the server could not listen on ``host:port``: the
    port is taken (another ``pavlov serve``?) or ``host`` is no address of this machine.
    Without this check the app built its view database and started its simulation first,
    and then uvicorn stopped with its own one-line error."""
    import errno
    import socket

    try:
        family, kind, proto, _, address = socket.getaddrinfo(
            host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE
        )[0]
    except socket.gaierror as error:
        raise CliError(f"--host {host}: not a name or address here ({error.strerror})") from None
    with socket.socket(family, kind, proto) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as uvicorn binds
        try:
            sock.bind(address)
        except OSError as error:
            hint = " (another pavlov serve? pick another --port)" if (
                error.errno == errno.EADDRINUSE) else ""  # fmt: skip
            raise CliError(f"cannot listen on {host}:{port}: {error.strerror}{hint}") from None


def _db_upgrade(args: argparse.Namespace) -> int:
    from storage.migrate import current_revision, upgrade

    engine = _checked_engine(args.db)
    try:
        upgrade(engine)
        print(f"pavlov: database {redacted(engine.url)} is at revision {current_revision(engine)}")
    finally:
        engine.dispose()
    return 0


# ---------------------------------------------------------------- collect


def _collect(args: argparse.Namespace) -> int:
    if args.n < 1 or args.every < 1:
        raise CliError("--n and --every must be at least 1")
    from storage.migrate import upgrade

    world = _world(args)
    engine = _checked_engine(args.db)
    try:
        upgrade(engine)
        stored = collect_examples(
            world, engine, n=args.n, kind=args.kind, oracle=args.labeller == "oracle",
            seed=args.seed, every=args.every, progress=lambda line: print(line, file=sys.stderr),
        )  # fmt: skip
    finally:
        engine.dispose()
    what = "grid" if args.kind == "grids" else "camera"
    print(f"pavlov: stored {stored} {what} examples in {redacted(engine.url)}")
    return 0


WARM_UP_STEPS = 20
"""Steps driven before the first example, so the grid has seen a few scans."""


def collect_examples(
    world: World,
    engine: Engine,
    *,
    n: int,
    kind: str,
    oracle: bool,
    seed: int,
    every: int,
    progress: Callable[[str], None],
) -> int:
    """Wander on ``world`` and store ``n`` examples, one every ``every`` steps; return n.

    ``kind="grids"``: the local occupancy grid with the oracle's features (always, as
    ``oracle_*``; as labels too when ``oracle``). ``kind="camera"``: the colour camera
    image from the ``lab`` start, the visible can as hidden truth and, when
    ``oracle``, the trash-can labels it implies.
    """
    from core.perception import OccupancyGrid
    from core.sim.env import PavlovSim
    from core.sim.wander import Wanderer

    sim = PavlovSim(world)
    options = {"start": "lab"} if kind == "camera" and "lab" in world.starts else None
    obs, info = sim.reset(seed=seed, options=options)
    wanderer = Wanderer(np.random.default_rng([seed, 1]))
    grid = OccupancyGrid(sim.config.sonar)
    grid.integrate(obs["sonar"])
    sessions = session_factory(engine)
    with transaction(sessions) as session:
        map_id = get_or_create_map(session=session, name=world.name, map_json=world.source_json).id
    store = _store_grid if kind == "grids" else _store_camera
    stored, step, report_every = 0, 0, max(1, n // 10)
    while stored < n:
        obs, _, _, _, info = sim.step(wanderer.act(obs))
        grid.move(obs["odometry_delta"])
        grid.integrate(obs["sonar"])
        step += 1
        if step <= WARM_UP_STEPS or (step - WARM_UP_STEPS) % every:
            continue
        with transaction(sessions) as session:
            store(session, sim, grid, info, map_id=map_id, seed=seed, oracle=oracle)
        stored += 1
        if stored % report_every == 0 or stored == n:
            progress(f"pavlov: collect: {stored}/{n} examples ({100 * stored // n}%)")
    return stored


def _store_grid(session: Session, sim: Any, grid: Any, info: dict[str, Any], *,
                map_id: int, seed: int, oracle: bool) -> None:  # fmt: skip
    from core.perception import oracle_features

    features = oracle_features(sim.world, info["true_pose"])
    truth = {d: FEATURES[int(k)] for d, k in zip(DIRECTIONS, features, strict=True)}
    add_grid_example(
        session=session, map_id=map_id, seed=seed, occupancy_logodds=grid.logodds,
        true_pose=info["true_pose"], odom_pose=sim.odometric_pose, source="collect",
        oracle_labels=truth, labels=truth if oracle else None,
        labeller="oracle" if oracle else None,
    )  # fmt: skip


def _store_camera(session: Session, sim: Any, grid: Any, info: dict[str, Any], *,
                  map_id: int, seed: int, oracle: bool) -> None:  # fmt: skip
    from core.learn.hsi import trashcan_labels
    from core.sim.camera import visible_can
    from storage.models import CAMERA_LABELS

    seen = visible_can(sim.world, info["true_pose"])
    bearing, distance = seen if seen is not None else (None, None)
    can = sim.world.trash_can()
    labels = None
    if oracle:
        flags = trashcan_labels(bearing, distance)
        labels = {name: bool(flag) for name, flag in zip(CAMERA_LABELS, flags, strict=True)}
    add_camera_example(
        session=session, map_id=map_id, seed=seed, image_rgb=sim.render_camera(),
        true_pose=info["true_pose"], can_position=can.position if can is not None else None,
        can_bearing_rad=bearing, can_distance_m=distance, labels=labels,
        labeller="oracle" if oracle else None,
    )  # fmt: skip


# ---------------------------------------------------------------- sim / experiment


def _sim(args: argparse.Namespace) -> int:
    world = _world(args)
    try:
        from core.experiments.sim_snapshot import run_sim
    except ImportError as error:
        raise CliError(f"sim needs core.experiments.sim_snapshot: {error}") from error
    path = run_sim(world, seed=args.seed, steps=args.steps, out_dir=args.out)
    print(path)
    return 0


def _experiment(args: argparse.Namespace) -> int:
    name = args.name
    module_name = f"core.experiments.{name}"
    if not name.isidentifier():
        raise CliError(f"unknown experiment {name!r}{_known_experiments()}")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as error:
        if error.name not in (module_name, "core.experiments"):
            raise  # the experiment exists but something it imports does not
        raise CliError(f"unknown experiment {name!r}{_known_experiments()}") from error
    if not callable(getattr(module, "main", None)):
        raise CliError(f"unknown experiment {name!r}: {module_name} has no main(argv)")
    with sigterm_unwinds():
        if name == "teach":  # its pose-difference cache may live in the database (--db)
            engines: list[Engine] = []
            try:
                return int(module.main(list(args.args), pose_cache=_pose_cache(engines)) or 0)
            finally:
                for engine in engines:
                    engine.dispose()
        return int(module.main(list(args.args)) or 0)


def _pose_cache(engines: list[Engine]) -> Callable[[str, World, str], Any]:
    """The teaching experiment's cache factory: its estimates in the database at ``url``
    (migrated first); each engine it opens is appended to ``engines`` for the caller to
    dispose of."""

    def open_cache(url: str, world: World, key: str) -> Any:
        from storage.migrate import upgrade
        from storage.pose_cache import DatabasePoseDiffCache

        engine = _checked_engine(url)
        engines.append(engine)
        upgrade(engine)
        sessions = session_factory(engine)
        with transaction(sessions) as session:
            map_id = get_or_create_map(session=session, name=world.name,
                                       map_json=world.source_json).id  # fmt: skip
        return DatabasePoseDiffCache(sessions, map_id, key)

    return open_cache


def _known_experiments() -> str:
    try:
        import pkgutil

        package = importlib.import_module("core.experiments")
    except ImportError:
        return ""
    names = sorted(m.name for m in pkgutil.iter_modules(package.__path__) if not m.ispkg)
    return f"; known: {', '.join(names)}" if names else ""
