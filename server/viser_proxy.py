"""Serve the viser client from the FastAPI app, so the workbench is one address.

The viser server runs inside the same process on its own port; this router serves
viser's single-file web client at `/viser/` and relays its websocket, which the client
opens at its own URL (`ws://<host>/viser`), to that port. The browser never sees the
second port.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Sequence
from pathlib import Path

import viser
import websockets
from fastapi import APIRouter, WebSocket, WebSocketDisconnect
from fastapi.responses import HTMLResponse, RedirectResponse
from websockets.typing import Subprotocol

PREFIX = "/viser"


def viser_router(viser_ports: Sequence[int]) -> APIRouter:
    """Routes for the embedded scene: the client page and its websocket relay.

    Each browser tab's websocket goes to the viser server relaying the fewest tabs.
    """
    router = APIRouter()
    client_page = (Path(viser.__file__).parent / "client" / "build" / "index.html").read_bytes()
    tabs = dict.fromkeys(viser_ports, 0)  # tabs relayed to each port (one event loop: no lock)

    @router.get(f"{PREFIX}/", include_in_schema=False)
    def page() -> HTMLResponse:
        return HTMLResponse(client_page)

    @router.get(PREFIX, include_in_schema=False)
    def page_redirect() -> RedirectResponse:
        return RedirectResponse(f"{PREFIX}/")

    @router.websocket(PREFIX)
    async def relay(browser: WebSocket) -> None:
        requested = [
            p.strip()
            for p in browser.headers.get("sec-websocket-protocol", "").split(",")
            if p.strip()
        ]
        port = min(tabs, key=tabs.__getitem__)
        tabs[port] += 1
        try:
            await _relay(browser, f"ws://127.0.0.1:{port}", requested)
        finally:
            tabs[port] -= 1

    return router


async def _relay(browser: WebSocket, upstream_url: str, requested: list[str]) -> None:
    """Pass one tab's websocket messages both ways until either side closes."""
    try:
        upstream = await websockets.connect(
            upstream_url,
            subprotocols=[Subprotocol(p) for p in requested] or None,
            max_size=None,
        )
    except OSError:
        await browser.close(code=1011)
        return
    await browser.accept(subprotocol=upstream.subprotocol)

    async def browser_to_viser() -> None:
        while True:
            message = await browser.receive()
            if message["type"] == "websocket.disconnect":
                return
            data = message.get("bytes")
            await upstream.send(data if data is not None else message.get("text", ""))

    async def viser_to_browser() -> None:
        async for data in upstream:
            if isinstance(data, bytes):
                await browser.send_bytes(data)
            else:
                await browser.send_text(data)

    tasks = [asyncio.create_task(browser_to_viser()), asyncio.create_task(viser_to_browser())]
    try:
        await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for task in tasks:
            task.cancel()
        with contextlib.suppress(Exception):
            await upstream.close()
        with contextlib.suppress(WebSocketDisconnect, RuntimeError):
            await browser.close()
