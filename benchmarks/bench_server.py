"""Server benchmark: ``GET /api/robot`` latency under 20 concurrent clients, the sim loop's
achieved rate while it is being polled, and the label round trip.

The app runs in this process (uvicorn in a thread on a free loopback port, SQLite in a
temporary directory, the sim at 10 Hz in wander mode, the viser scene on when
``server.scene`` is importable). All traffic goes to 127.0.0.1.

Usage::

    python benchmarks/bench_server.py          # readable table
    python benchmarks/bench_server.py --json   # one JSON object

The 20 clients run in a child process (as browsers would), so their own work does not
compete with the server for its interpreter lock; they are threads there, each with
its own connection. Expect 10-40% run to run on a busy machine.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import statistics
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from pathlib import Path

import httpx
import numpy as np

from server.app import create_app
from server.inprocess import free_port, serve_in_thread
from server.settings import Settings

CLIENTS = 20
REQUESTS_PER_CLIENT = 100
"""2000 requests in all."""
ROUNDTRIPS = 50
MIN_SAMPLE_S = 3.0
"""The sim rate is sampled for at least this long."""
LABELS = {"front": "wall", "left": "door", "back": "opening", "right": "wall"}
TARGETS = {"robot_get_p99_ms": 20.0, "sim_loop_hz": 10.0}


def _scene_available() -> bool:
    try:
        from server.scene import SceneAdapter  # noqa: F401
        from server.scene.proxy import make_viser_router  # noqa: F401
    except ImportError:
        return False
    return True


@contextmanager
def running_server(viser: bool) -> Iterator[str]:
    """The app served on a free loopback port; yields its base URL."""
    with tempfile.TemporaryDirectory() as tmp:
        port = free_port()
        settings = Settings(db_url=f"sqlite:///{Path(tmp) / 'bench.sqlite'}", viser=viser,
                            rate_hz=10.0, port=port)  # fmt: skip
        with serve_in_thread(create_app(settings), port, start_timeout_s=30.0) as url:
            yield url


def robot_get_latencies(base: str) -> list[float]:
    """Seconds per ``GET /api/robot``, CLIENTS clients each sending REQUESTS_PER_CLIENT."""
    latencies: list[float] = []
    lock = threading.Lock()
    start = threading.Barrier(CLIENTS)

    def client() -> None:
        mine = []
        with httpx.Client(base_url=base, timeout=10) as http:
            start.wait()
            for _ in range(REQUESTS_PER_CLIENT):
                began = time.perf_counter()
                http.get("/api/robot").raise_for_status()
                mine.append(time.perf_counter() - began)
        with lock:
            latencies.extend(mine)

    threads = [threading.Thread(target=client) for _ in range(CLIENTS)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    return latencies


def sample_sim_hz(base: str, stop: threading.Event, samples: list[float]) -> None:
    """Read achieved_hz every 0.25 s until ``stop`` is set and MIN_SAMPLE_S has passed."""
    began = time.monotonic()
    with httpx.Client(base_url=base, timeout=10) as http:
        while not stop.is_set() or time.monotonic() - began < MIN_SAMPLE_S:
            samples.append(float(http.get("/api/robot").json()["achieved_hz"]))
            time.sleep(0.25)


def label_roundtrips(base: str) -> list[float]:
    """Seconds per POST /api/grids (with labels) followed by GET of the stored row."""
    times = []
    with httpx.Client(base_url=base, timeout=10) as http:
        for _ in range(ROUNDTRIPS):
            began = time.perf_counter()
            created = http.post("/api/grids", json={"labels": LABELS})
            created.raise_for_status()
            http.get(f"/api/grids/{created.json()['id']}").raise_for_status()
            times.append(time.perf_counter() - began)
    return times


def run(scene: bool = True) -> dict[str, float | bool | int]:
    """Every figure of the benchmark (with the viser scene when ``scene`` and available)."""
    viser = scene and _scene_available()
    with running_server(viser) as base:
        httpx.post(f"{base}/api/robot/command", json={"action": "wander"}).raise_for_status()
        time.sleep(1.2)  # let achieved_hz fill its one-second window
        samples: list[float] = []
        stop = threading.Event()
        sampler = threading.Thread(target=sample_sim_hz, args=(base, stop, samples))
        sampler.start()
        spawn = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=1, mp_context=spawn) as clients:
            latencies = clients.submit(robot_get_latencies, base).result()
        stop.set()
        sampler.join()
        roundtrips = label_roundtrips(base)
    ms = np.asarray(latencies) * 1e3
    return {
        "robot_get_p50_ms": round(float(np.percentile(ms, 50)), 3),
        "robot_get_p99_ms": round(float(np.percentile(ms, 99)), 3),
        "robot_get_requests": len(latencies),
        "clients": CLIENTS,
        "sim_loop_hz": round(statistics.fmean(samples), 2),
        "sim_loop_target_hz": 10.0,
        "label_roundtrip_ms": round(statistics.median(roundtrips) * 1e3, 3),
        "scene": viser,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--no-scene", action="store_true", help="without the viser scene")
    args = parser.parse_args(argv)
    figures = run(scene=not args.no_scene)
    if args.json:
        print(json.dumps(figures))
        return 0
    print(f"{'figure':<24}{'value':>12}  target")
    for name, value in figures.items():
        target = TARGETS.get(name)
        hint = "" if target is None else ("<= " if name.endswith("_ms") else ">= ") + str(target)
        print(f"{name:<24}{value!s:>12}  {hint}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
