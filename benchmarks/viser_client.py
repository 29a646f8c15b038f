"""A lightweight websocket client speaking viser's protocol, for load tests without browsers.

It does what viser's web client does on the wire and nothing more: it opens the websocket
with the subprotocol `viser-v<version>`, announces a camera (viser registers a client, and
the workbench starts its session, on the first `ViewerCameraMessage`), decodes the server's
batches (8-byte sizes, zstd-compressed msgpack, raw binary buffers after it), keeps the
GUI elements it is told about, and sends a slider change as the browser does: a msgpack
`GuiUpdateMessage` with the element's uuid and `{"value": ...}`.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import msgspec.msgpack
import viser
import websockets
import zstandard
from websockets.typing import Subprotocol

READOUT_PREFIX = "**Minimum stability margin:**"
FRAME_NODE = "/com"  # moved on every playback frame (server/scene.py, RobotView.show)


@dataclass
class GuiElement:
    """A GUI element as the server announced it."""

    uuid: str
    kind: str
    label: str | None
    container_uuid: str
    value: Any = None


@dataclass
class ViserClient:
    """One viser client on one websocket.

    Args:
        url: The websocket address, e.g. `ws://127.0.0.1:8000/viser` (the app's relay).
    """

    url: str
    elements: dict[str, GuiElement] = field(default_factory=dict)
    markdown: dict[str, str] = field(default_factory=dict)
    frames: int = 0
    bytes_received: int = 0
    closed_reason: str = ""
    _ws: Any = None
    _reader: asyncio.Task | None = None
    _changed: asyncio.Condition | None = None
    _on_markdown: list[Callable[[str, str, float], None]] = field(default_factory=list)

    async def connect(self, timeout_s: float = 30.0) -> None:
        """Open the websocket and announce a camera, as the browser does."""
        self._changed = asyncio.Condition()
        self._ws = await asyncio.wait_for(
            websockets.connect(
                self.url,
                subprotocols=[Subprotocol(f"viser-v{viser.__version__}")],
                max_size=None,
                open_timeout=timeout_s,
            ),
            timeout_s,
        )
        self._reader = asyncio.create_task(self._read())
        await self.send(
            {
                "type": "ViewerCameraMessage",
                "wxyz": (1.0, 0.0, 0.0, 0.0),
                "position": (0.55, -1.25, 0.75),
                "fov": 1.0,
                "near": 0.01,
                "far": 1000.0,
                "image_height": 900,
                "image_width": 1400,
                "look_at": (0.3, 0.0, 0.3),
                "up_direction": (0.0, 0.0, 1.0),
            }
        )

    async def close(self) -> None:
        if self._ws is not None:
            with contextlib.suppress(Exception):
                await self._ws.close()
        if self._reader is not None:
            self._reader.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await self._reader

    async def send(self, message: dict[str, Any]) -> None:
        await self._ws.send(msgspec.msgpack.encode(message))

    async def set_value(self, uuid: str, value: Any) -> None:
        """Send a GUI input's new value, as the browser does when a slider moves."""
        await self.send({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": value}})

    # -- what the server told us --------------------------------------------------------

    def find(self, label: str, folder_prefix: str | None = None) -> GuiElement:
        """The element labelled `label`, inside the folder whose label starts with the prefix."""
        for element in self.elements.values():
            if element.label != label:
                continue
            if folder_prefix is None:
                return element
            folder = self.elements.get(element.container_uuid)
            if folder is not None and (folder.label or "").startswith(folder_prefix):
                return element
        raise KeyError(f"no GUI element {label!r} in a folder {folder_prefix!r}")

    def markdown_uuid(self, prefix: str) -> str | None:
        for uuid, content in self.markdown.items():
            if content.startswith(prefix):
                return uuid
        return None

    async def wait_until(self, predicate: Callable[[], bool], timeout_s: float) -> None:
        """Wait until the predicate holds over what has been received (TimeoutError if not)."""
        assert self._changed is not None
        async with self._changed:
            await asyncio.wait_for(self._changed.wait_for(predicate), timeout_s)

    async def wait_ready(self, timeout_s: float = 120.0) -> str:
        """Wait for the session's readout; returns its uuid."""
        await self.wait_until(
            lambda: self.markdown_uuid(READOUT_PREFIX) is not None or bool(self.closed_reason),
            timeout_s,
        )
        if self.closed_reason:
            raise ConnectionError(self.closed_reason)
        uuid = self.markdown_uuid(READOUT_PREFIX)
        assert uuid is not None
        return uuid

    async def edit_until_update(
        self, slider_uuid: str, value: float, markdown_uuid: str, timeout_s: float
    ) -> float:
        """Send a slider value; seconds until that markdown's content changes.

        The clock starts just before the message is sent and stops when the batch carrying
        the changed content has arrived (before it is decoded).
        """
        before = self.markdown.get(markdown_uuid)
        arrived: asyncio.Future[float] = asyncio.get_running_loop().create_future()

        def watch(uuid: str, content: str, received_s: float) -> None:
            if uuid == markdown_uuid and content != before and not arrived.done():
                arrived.set_result(received_s)

        self._on_markdown.append(watch)
        try:
            started = time.perf_counter()
            await self.set_value(slider_uuid, value)
            return await asyncio.wait_for(arrived, timeout_s) - started
        finally:
            self._on_markdown.remove(watch)

    # -- the wire ---------------------------------------------------------------------

    async def _read(self) -> None:
        decompressor = zstandard.ZstdDecompressor()
        try:
            async for data in self._ws:
                received_s = time.perf_counter()
                if not isinstance(data, bytes):
                    continue
                self.bytes_received += len(data)
                inner_len = int.from_bytes(data[0:8], "little")
                compressed_len = int.from_bytes(data[8:16], "little")
                inner = decompressor.decompress(
                    data[16 : 16 + compressed_len], max_output_size=inner_len
                )
                batch = msgspec.msgpack.decode(inner)
                for message in batch["messages"]:
                    self._handle(message, received_s)
                assert self._changed is not None
                async with self._changed:
                    self._changed.notify_all()
        except websockets.ConnectionClosed as closed:
            self.closed_reason = f"closed: {closed}"
        except Exception as error:  # a batch this client cannot decode: say so, not hang
            self.closed_reason = f"client error: {type(error).__name__}: {error}"
            raise
        finally:
            if not self.closed_reason:
                self.closed_reason = "closed"
            if self._changed is not None:
                async with self._changed:
                    self._changed.notify_all()

    def _handle(self, message: dict[str, Any], received_s: float) -> None:
        kind = message["type"]
        if kind == "SetPositionMessage":
            if message.get("name") == FRAME_NODE:
                self.frames += 1
        elif kind == "GuiUpdateMessage":
            uuid, updates = message["uuid"], message["updates"]
            element = self.elements.get(uuid)
            if element is not None and "value" in updates:
                element.value = updates["value"]
            if "_markdown" in updates:
                self._set_markdown(uuid, updates["_markdown"], received_s)
        elif kind == "GuiRemoveMessage":
            self.elements.pop(message["uuid"], None)
            self.markdown.pop(message["uuid"], None)
        elif kind.startswith("Gui") and kind.endswith("Message") and "uuid" in message:
            props = message.get("props") or {}
            self.elements[message["uuid"]] = GuiElement(
                uuid=message["uuid"],
                kind=kind,
                label=props.get("label"),
                container_uuid=message.get("container_uuid", ""),
                value=message.get("value"),
            )
            if kind == "GuiMarkdownMessage":
                self._set_markdown(message["uuid"], props.get("_markdown", ""), received_s)

    def _set_markdown(self, uuid: str, content: str, received_s: float) -> None:
        self.markdown[uuid] = content
        for watch in list(self._on_markdown):
            watch(uuid, content, received_s)


def percentile(values: list[float], q: float) -> float:
    """The q-th percentile (0–100), nearest rank: an edit that timed out (inf) counts."""
    if not values:
        return math.nan
    ordered = sorted(values)
    return ordered[max(0, math.ceil(q / 100.0 * len(ordered)) - 1)]
