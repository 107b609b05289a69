"""Serve viser's web client from the app and forward its websocket to viser.

So the teacher needs one address: ``GET /viser/`` is viser's built client page
(one self-contained ``index.html``: scripts, styles and fonts are inlined, and
the environment map comes over the socket). The client connects its websocket
to its own URL without the trailing slash, ``ws://<host>/viser``; that route
opens a connection to viser on loopback, accepts the browser with the same
``viser-v<version>`` subprotocol, and copies frames both ways until either side
closes.
"""

from __future__ import annotations

import asyncio
import contextlib
import gzip
import logging
from collections.abc import Callable
from functools import cache
from pathlib import Path

import viser
import websockets
from fastapi import APIRouter, Request, WebSocket, WebSocketDisconnect
from fastapi.responses import RedirectResponse, Response
from websockets.asyncio.client import ClientConnection, connect

log = logging.getLogger(__name__)

CLIENT_INDEX = Path(viser.__file__).resolve().parent / "client" / "build" / "index.html"
"""viser's built client page."""
SUBPROTOCOL = f"viser-v{viser.__version__}"
"""The websocket subprotocol of the installed viser (client and server must match)."""


@cache
def _client_page() -> tuple[bytes, bytes]:
    """viser's client page, plain and gzipped (read once)."""
    page = CLIENT_INDEX.read_bytes()
    return page, gzip.compress(page, compresslevel=6)


def make_viser_router(get_port: Callable[[], int | None]) -> APIRouter:
    """Routes ``/viser/`` (the client page) and websocket ``/viser`` (the proxy).

    Args:
        get_port: returns viser's port on 127.0.0.1 now, or None while it is not running.
    """
    router = APIRouter(tags=["viser"])

    @router.get("/viser", include_in_schema=False)
    def redirect_viser() -> RedirectResponse:
        return RedirectResponse("/viser/")

    @router.get("/viser/", include_in_schema=False)
    def get_viser_client(request: Request) -> Response:
        page, page_gz = _client_page()
        headers = {"Cache-Control": "no-cache"}
        if "gzip" in request.headers.get("accept-encoding", ""):
            headers["Content-Encoding"] = "gzip"
            return Response(page_gz, media_type="text/html; charset=utf-8", headers=headers)
        return Response(page, media_type="text/html; charset=utf-8", headers=headers)

    @router.websocket("/viser")
    async def proxy_viser(websocket: WebSocket) -> None:
        await _proxy(websocket, get_port())

    return router


async def _proxy(websocket: WebSocket, port: int | None) -> None:
    offered = websocket.scope.get("subprotocols") or []
    subprotocol = next((p for p in offered if p.startswith("viser-v")), None)
    if port is None:
        await websocket.close(code=1013, reason="the 3D scene is not running")
        return
    try:
        upstream = await connect(
            f"ws://127.0.0.1:{port}",
            subprotocols=[subprotocol] if subprotocol else None,  # type: ignore[list-item]
            max_size=None,
            compression=None,
            open_timeout=5,
        )
    except (OSError, websockets.exceptions.WebSocketException, TimeoutError) as exc:
        log.warning("cannot reach viser on port %s: %s", port, exc)
        await websocket.close(code=1011, reason="cannot reach the 3D scene")
        return
    await websocket.accept(subprotocol=subprotocol)
    async with upstream:
        tasks = [
            asyncio.create_task(_browser_to_viser(websocket, upstream)),
            asyncio.create_task(_viser_to_browser(upstream, websocket)),
        ]
        try:
            await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
        finally:
            for task in tasks:
                task.cancel()
            for task in tasks:
                with contextlib.suppress(asyncio.CancelledError, Exception):
                    await task
    with contextlib.suppress(Exception):
        await websocket.close()


async def _browser_to_viser(websocket: WebSocket, upstream: ClientConnection) -> None:
    try:
        while True:
            message = await websocket.receive()
            if message["type"] == "websocket.disconnect":
                return
            if message.get("bytes") is not None:
                await upstream.send(message["bytes"])
            elif message.get("text") is not None:
                await upstream.send(message["text"])
    except (WebSocketDisconnect, websockets.exceptions.ConnectionClosed):
        return


async def _viser_to_browser(upstream: ClientConnection, websocket: WebSocket) -> None:
    try:
        async for data in upstream:
            if isinstance(data, bytes):
                await websocket.send_bytes(data)
            else:
                await websocket.send_text(data)
    except (WebSocketDisconnect, websockets.exceptions.ConnectionClosed, RuntimeError):
        return
