"""A real static HTTP server on loopback (aiohttp's file handler: Range requests, no
directory listings), run in a thread, counting the bytes it sends."""

from __future__ import annotations

import asyncio
import socket
import threading
from pathlib import Path

from aiohttp import web


class StaticServer:
    """``with StaticServer(root) as srv: srv.url`` serves ``root`` at ``http://127.0.0.1:P``."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.requests = 0
        self.bytes_sent = 0
        self.statuses: list[int] = []

    async def _count(self, request: web.Request, response: web.StreamResponse) -> None:
        self.requests += 1
        self.statuses.append(response.status)
        self.bytes_sent += int(response.headers.get("Content-Length", 0))

    def reset(self) -> None:
        self.requests = self.bytes_sent = 0
        self.statuses = []

    def __enter__(self) -> StaticServer:
        app = web.Application()
        app.router.add_static("/", str(self.root), show_index=False)
        app.on_response_prepare.append(self._count)
        self._loop = asyncio.new_event_loop()
        self._runner = web.AppRunner(app, access_log=None)
        self._loop.run_until_complete(self._runner.setup())
        sock = socket.socket()
        sock.bind(("127.0.0.1", 0))
        self.url = f"http://127.0.0.1:{sock.getsockname()[1]}"
        self._loop.run_until_complete(web.SockSite(self._runner, sock).start())
        self._thread = threading.Thread(target=self._loop.run_forever, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        asyncio.run_coroutine_threadsafe(self._runner.cleanup(), self._loop).result(10)
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(10)
