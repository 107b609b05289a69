"""The container files name commands and paths that exist (no Docker engine is needed).

The image itself is not built here (this machine has no Docker engine); these checks keep
the files from drifting away from the CLI and the layout.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import yaml

from server.cli import _parser

ROOT = Path(__file__).resolve().parent.parent
DOCKERFILE = ROOT / "docker" / "Dockerfile"


def test_dockerfile_copies_existing_folders_and_runs_a_valid_command() -> None:
    text = DOCKERFILE.read_text()
    copies = re.findall(r"^COPY (\S+) ", text, flags=re.M)
    assert {"core", "storage", "server", "web"} <= set(copies)
    for path in copies:
        assert (ROOT / path).exists(), path
    assert "torch==2.13.0" in text  # the same pin as pyproject.toml
    cmd = json.loads(re.search(r"^CMD (\[.*\])$", text, flags=re.M).group(1))
    assert cmd[0] == "pavlov"
    args = _parser().parse_args(cmd[1:])
    assert args.run.__name__ == "_serve" and args.host == "0.0.0.0" and args.port == 8000


def test_compose_runs_the_app_on_postgresql() -> None:
    spec = yaml.safe_load((ROOT / "docker" / "compose.yml").read_text())
    app, db = spec["services"]["app"], spec["services"]["db"]
    assert app["build"]["dockerfile"] == "docker/Dockerfile"
    assert app["depends_on"]["db"]["condition"] == "service_healthy"
    args = _parser().parse_args(app["command"][1:])
    assert args.run.__name__ == "_serve" and args.db.startswith("postgresql+psycopg://")
    env = db["environment"]
    assert args.db.endswith(f"@db:5432/{env['POSTGRES_DB']}")
    assert f"{env['POSTGRES_USER']}:{env['POSTGRES_PASSWORD']}@" in args.db
