"""The ``pavlov`` command: migrations, collection, and clear failures with exit status 2."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest
from sqlalchemy import inspect

from core.world import builtin_map_path
from server.cli import main
from server.inprocess import free_port
from storage.db import make_engine, session_factory, transaction
from storage.models import CameraExample, GridExample

REPO = Path(__file__).resolve().parent.parent
UNREACHABLE_DB = "postgresql+psycopg://postgres:secret@127.0.0.1:1/none"


def pavlov(*args: str, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    """Run ``python -m server ARGS`` (what the ``pavlov`` script runs) in a subprocess."""
    return subprocess.run(
        [sys.executable, "-m", "server", *args],
        cwd=REPO, capture_output=True, text=True, timeout=timeout, check=False,
    )  # fmt: skip


def rows(url: str, model: type) -> list:
    engine = make_engine(url)
    try:
        with transaction(session_factory(engine)) as session:
            return list(session.query(model).order_by(model.id))
    finally:
        engine.dispose()


@pytest.fixture
def bad_map(tmp_path: Path) -> Path:
    doc = json.loads(builtin_map_path().read_text(encoding="utf-8"))
    doc["walls"][3]["material"] = "glass"
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc), encoding="utf-8")
    return path


def test_db_upgrade_creates_the_tables(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    url = f"sqlite:///{tmp_path / 'new.sqlite'}"
    assert main(["db", "upgrade", "--db", url]) == 0
    engine = make_engine(url)
    try:
        tables = set(inspect(engine).get_table_names())
    finally:
        engine.dispose()
    assert {"maps", "grid_examples", "camera_examples", "alembic_version"} <= tables
    assert "revision" in capsys.readouterr().out


def test_serve_with_an_unreachable_database_exits_2() -> None:
    result = pavlov("serve", "--db", UNREACHABLE_DB, "--port", "1")
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("pavlov: cannot reach database postgresql+psycopg://postgres:***@")
    assert "secret" not in result.stderr
    assert "Uvicorn" not in result.stderr


def test_serve_with_a_bad_map_exits_2_naming_the_field(bad_map: Path) -> None:
    result = pavlov("serve", "--map", str(bad_map), "--port", "1")
    assert result.returncode == 2
    assert result.stderr.strip() == (
        f"pavlov: map {bad_map}: walls[3].material: must be one of ['smooth', 'rough'], got 'glass'"
    )


def test_serve_on_a_port_in_use_exits_2_before_starting(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """Before, the app built its view database and ran its simulation, then uvicorn quit."""
    import socket

    db = tmp_path / "p.sqlite"
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert main(["serve", "--port", str(port), "--db", f"sqlite:///{db}"]) == 2
    err = capsys.readouterr().err
    assert err == (f"pavlov: cannot listen on 127.0.0.1:{port}: Address already in use "
                   "(another pavlov serve? pick another --port)\n")  # fmt: skip
    assert "Uvicorn" not in err and "views" not in err


def test_serve_on_a_host_that_is_not_here_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    db = f"sqlite:///{tmp_path / 'p.sqlite'}"
    assert main(["serve", "--host", "999.1.1.1", "--port", "8000", "--db", db]) == 2
    assert capsys.readouterr().err.startswith("pavlov: --host 999.1.1.1: not a name or address")


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--rate", "0"], "argument --rate: rate must be between 0.5 and 50 Hz, got 0.0"),
        (["--rate", "51"], "argument --rate: rate must be between 0.5 and 50 Hz, got 51.0"),
        (["--rate", "fast"], "argument --rate: must be a number, got 'fast'"),
        (["--scene-fps", "0"], "argument --scene-fps: must be more than 0 and at most 60, got 0"),
        (["--scene-fps", "nan"], "argument --scene-fps: must be more than 0 and at most 60, got"),
    ],
)
def test_serve_refuses_a_rate_out_of_range_before_starting(
    args: list[str], message: str, capsys: pytest.CaptureFixture
) -> None:
    with pytest.raises(SystemExit) as stopped:
        main(["serve", *args, "--port", "1"])
    assert stopped.value.code == 2
    assert f"pavlov serve: error: {message}" in capsys.readouterr().err


NOT_A_URL = "not a database URL (dialect[+driver]://user:password@host/database, or sqlite:///PATH)"


@pytest.mark.parametrize(
    ("argv", "prog", "message"),
    [
        (["serve", "--port", "99999"], "serve",
         "argument --port: must be from 1 to 65535, got 99999"),
        (["serve", "--port", "-1"], "serve", "argument --port: must be from 1 to 65535, got -1"),
        (["serve", "--seed", "-1"], "serve",
         "argument --seed: must be from 0 to 2147483647, got -1"),
        (["serve", "--db", "notaurl"], "serve", f"argument --db: {NOT_A_URL}"),
        (["serve", "--db", "foo://x"], "serve",
         "argument --db: no database driver for 'foo' (e.g. sqlite, postgresql+psycopg)"),
        (["db", "upgrade", "--db", "notaurl"], "db upgrade", f"argument --db: {NOT_A_URL}"),
        (["collect", "--n", "2", "--labeller", "oracle", "--seed", "3000000000"], "collect",
         "argument --seed: must be from 0 to 2147483647, got 3000000000"),
        (["sim", "--steps", "0", "--out", "x"], "sim",
         "argument --steps: must be at least 1, got 0"),
        (["experiment", "teach", "--seed", "-1", "--out", "x"], "experiment teach",
         "argument --seed: must be from 0 to 2147483647, got -1"),
        (["experiment", "teach", "--workers", "0", "--out", "x"], "experiment teach",
         "argument --workers: must be at least 1, got 0"),
        (["experiment", "teach", "--seeds", "0", "--out", "x"], "experiment teach",
         "argument --seeds: must be at least 1, got 0"),
        (["experiment", "navigate", "--laps", "0", "--out", "x"], "experiment navigate",
         "argument --laps: must be at least 1, got 0"),
        (["experiment", "recycle", "--runs", "two", "--out", "x"], "experiment recycle",
         "argument --runs: must be a whole number, got 'two'"),
        (["experiment", "features", "--seed", "1.5", "--out", "x"], "experiment features",
         "argument --seed: must be a whole number, got '1.5'"),
    ],
)  # fmt: skip
def test_a_bad_option_is_one_usage_error_before_anything_runs(
    argv: list[str], prog: str, message: str, capsys: pytest.CaptureFixture, tmp_path: Path
) -> None:
    """Each once gave a traceback, ran with nothing to do, or (``--port 99999``) hung."""
    with pytest.raises(SystemExit) as stopped:
        main([a if a != "x" else str(tmp_path / "out") for a in argv])
    assert stopped.value.code == 2
    assert f"pavlov {prog}: error: {message}" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()  # nothing was written


def test_the_command_line_and_the_api_take_the_same_seeds() -> None:
    from core.experiments.args import MAX_SEED as CLI_MAX
    from server.schemas import MAX_SEED as API_MAX

    assert CLI_MAX == API_MAX == 2**31 - 1


def test_missing_map_file_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    missing = tmp_path / "nowhere.json"
    url = f"sqlite:///{tmp_path / 'c.sqlite'}"
    args = ["collect", "--n", "1", "--labeller", "none", "--map", str(missing), "--db", url]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"pavlov: no such file: {missing}"


def test_collect_with_an_unreachable_database_exits_2(capsys: pytest.CaptureFixture) -> None:
    assert main(["collect", "--n", "1", "--labeller", "oracle", "--db", UNREACHABLE_DB]) == 2
    assert capsys.readouterr().err.startswith("pavlov: cannot reach database")


def test_collect_oracle_stores_labelled_grids(db_url: str, capsys: pytest.CaptureFixture) -> None:
    assert main(["collect", "--n", "5", "--labeller", "oracle", "--db", db_url, "--seed", "3"]) == 0
    stored = rows(db_url, GridExample)
    assert len(stored) == 5
    for row in stored:
        assert row.labeller == "oracle" and row.labelled_at is not None
        assert row.labels == row.oracle_labels and None not in row.labels.values()
        assert row.source == "collect" and row.seed == 3
    assert len({row.occupancy_logodds for row in stored}) == 5
    assert "5/5" in capsys.readouterr().err


def test_collect_none_leaves_grids_unlabelled(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'c.sqlite'}"
    assert main(["collect", "--n", "3", "--labeller", "none", "--db", url, "--every", "2"]) == 0
    stored = rows(url, GridExample)
    assert len(stored) == 3
    assert all(row.labelled_at is None and None not in row.oracle_labels.values() for row in stored)


def test_collect_is_reproducible(tmp_path: Path) -> None:
    grids = []
    for name in ("a", "b"):
        url = f"sqlite:///{tmp_path / name}.sqlite"
        assert main(["collect", "--n", "2", "--labeller", "none", "--db", url]) == 0
        grids.append([row.occupancy_logodds for row in rows(url, GridExample)])
    assert grids[0] == grids[1]


def test_collect_camera_stores_oracle_labelled_images(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'c.sqlite'}"
    assert main(["collect", "--n", "2", "--labeller", "oracle", "--kind", "camera",
                 "--db", url, "--every", "5"]) == 0  # fmt: skip
    stored = rows(url, CameraExample)
    assert len(stored) == 2
    for row in stored:
        assert row.labeller == "oracle" and None not in row.labels.values()
        assert row.image_rgb.shape == (100, 100, 3)
        # The labels follow from the hidden truth: no visible can, no label on.
        assert (row.can_distance_m is None) <= (not any(row.labels.values()))


def test_unknown_experiment_exits_2(capsys: pytest.CaptureFixture) -> None:
    assert main(["experiment", "no_such_thing"]) == 2
    assert "unknown experiment 'no_such_thing'" in capsys.readouterr().err
    assert main(["experiment", "../etc"]) == 2


def test_no_command_prints_help_and_exits_2(capsys: pytest.CaptureFixture) -> None:
    assert main([]) == 2
    assert "serve" in capsys.readouterr().err


@pytest.mark.slow
def test_serve_answers_logs_and_stops_on_ctrl_c(tmp_path: Path) -> None:
    port = free_port()
    url = f"sqlite:///{tmp_path / 'serve.sqlite'}"
    process = subprocess.Popen(
        [sys.executable, "-m", "server", "serve", "--no-viser", "--port", str(port), "--db", url],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 30
        health = None
        while time.monotonic() < deadline and process.poll() is None:
            try:
                health = httpx.get(f"http://127.0.0.1:{port}/api/health", timeout=1).json()
                break
            except httpx.HTTPError:
                time.sleep(0.2)
        assert health is not None and health["status"] == "ok" and health["sim_running"]
        process.send_signal(signal.SIGINT)
        assert process.wait(timeout=10) == 0
        output = process.stdout.read()
        # the app's own progress reaches the terminal, not only uvicorn's lines
        assert f"pavlov: up: map 'office' (id 1), database {url}" in output
        assert f"http://127.0.0.1:{port}/teach" in output  # where the dashboards are
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
