"""Serving an app inside this process: uvicorn on a daemon thread, for the browser tests
and the benchmarks (``pavlov serve`` runs uvicorn in the foreground instead)."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

__all__ = ["free_port", "serve_in_thread"]


def free_port() -> int:
    """A loopback TCP port that was free a moment ago (the app's settings need it first)."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


@contextmanager
def serve_in_thread(app: Any, port: int, *, start_timeout_s: float = 60.0) -> Iterator[str]:
    """Run the ASGI ``app`` under uvicorn at 127.0.0.1:``port`` on a daemon thread; yield
    its base URL, and stop it (graceful shutdown within 3 s) on leaving.

    Raises:
        RuntimeError: the server did not start within ``start_timeout_s`` seconds.
    """
    import uvicorn

    config = uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning",
                            timeout_graceful_shutdown=3)  # fmt: skip
    server = uvicorn.Server(config)
    thread = threading.Thread(target=server.run, name="uvicorn", daemon=True)
    thread.start()
    deadline = time.monotonic() + start_timeout_s
    while not server.started:
        if not thread.is_alive() or time.monotonic() > deadline:
            server.should_exit = True
            raise RuntimeError(f"the app did not start on 127.0.0.1:{port}")
        time.sleep(0.05)
    try:
        yield f"http://127.0.0.1:{port}"
    finally:
        server.should_exit = True
        thread.join(timeout=15)
