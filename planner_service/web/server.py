"""The live map's HTTP server: aiohttp in the daemon's event loop, GET only.

Routes: ``/`` (the page), ``/static/*`` (its script and style, from the package), ``/favicon.ico``,
``/events`` (server-sent events: the current state at once, then one message per cycle) and
``/state`` (the current state as one JSON document). Every other method is 405: nothing here can
change a plan. Everything the page needs is served from the package; the page's Content Security
Policy forbids fetching anything from elsewhere.

Loopback only unless ``web.allow_remote`` (a warning is logged then); and while loopback only,
requests naming another host in their ``Host`` header are refused, so that a web page elsewhere
cannot read the map through DNS rebinding.
"""

from __future__ import annotations

import asyncio
import contextlib
import ipaddress
import logging
from collections.abc import Awaitable, Callable
from dataclasses import replace
from importlib import resources
from pathlib import Path

from aiohttp import web

from planner_service.config import WebConfig
from planner_service.service import Service
from planner_service.web.hub import LiveHub

log = logging.getLogger(__name__)

STATIC = Path(str(resources.files("planner_service.web") / "static"))
KEEPALIVE_S = 15.0
"""A comment line to an idle page this often: a page gone away is noticed by the failed write."""
WRITE_TIMEOUT_S = 10.0
"""A page that has not taken a message for this long is dropped (its queue already coalesces)."""
SHUTDOWN_TIMEOUT_S = 2.0
HEADERS = {
    "Cache-Control": "no-store",
    "X-Content-Type-Options": "nosniff",
    "Content-Security-Policy": "default-src 'self'; img-src 'self' data:; frame-ancestors 'none'",
}

Handler = Callable[[web.Request], Awaitable[web.StreamResponse]]


class LiveMapServer:
    """Serves the live map of one ``Service``; ``start`` registers its observer."""

    def __init__(self, service: Service, settings: WebConfig) -> None:
        self.service = service
        self.settings = settings
        self.hub = LiveHub(service)
        self._runner: web.AppRunner | None = None
        self.port: int | None = None

    @property
    def url(self) -> str:
        """Where it serves (the port bound, when 0 was asked for)."""
        return replace(self.settings, port=self.port or self.settings.port).url

    async def start(self) -> str:
        """Bind and serve; returns the URL. Raises OSError (port in use)."""
        s = self.settings
        if not ipaddress.ip_address(s.host).is_loopback:
            log.warning(
                "live map served on %s, not loopback (web.allow_remote): anyone who reaches it "
                "sees every aircraft; it has no authentication", s.host
            )  # fmt: skip
        app = web.Application(middlewares=[self._guard])
        app.router.add_get("/", self._index)
        app.router.add_get("/favicon.ico", self._favicon)
        app.router.add_get("/events", self._events)
        app.router.add_get("/state", self._state)
        app.router.add_static("/static/", STATIC, follow_symlinks=False)
        runner = web.AppRunner(app, access_log=None, shutdown_timeout=SHUTDOWN_TIMEOUT_S)
        await runner.setup()
        try:
            site = web.TCPSite(runner, s.host, s.port)
            await site.start()
        except BaseException:
            await runner.cleanup()
            raise
        self._runner = runner
        self.port = _bound_port(runner, s.port)
        self.service.observers.append(self.hub.observe)
        log.info("live map on %s", self.url)
        return self.url

    async def stop(self) -> None:
        with contextlib.suppress(ValueError):
            self.service.observers.remove(self.hub.observe)
        self.hub.close()  # the event streams end; then the connections can close
        if self._runner is not None:
            await self._runner.cleanup()
            self._runner = None

    # --- handlers ---------------------------------------------------------------------------

    @web.middleware
    async def _guard(self, request: web.Request, handler: Handler) -> web.StreamResponse:
        if not self.settings.allow_remote and not _loopback_host(request.host):
            raise web.HTTPMisdirectedRequest(text="the live map answers loopback names only\n")
        response = await handler(request)
        response.headers.update(HEADERS)
        return response

    async def _index(self, request: web.Request) -> web.StreamResponse:
        return web.FileResponse(STATIC / "index.html")

    async def _favicon(self, request: web.Request) -> web.StreamResponse:
        return web.FileResponse(STATIC / "favicon.svg", headers={"Content-Type": "image/svg+xml"})

    async def _state(self, request: web.Request) -> web.StreamResponse:
        data = self.hub.current_json()
        if data is None:
            return web.json_response({"cycle": None}, status=200)
        return web.Response(body=data, content_type="application/json")

    async def _events(self, request: web.Request) -> web.StreamResponse:
        response = web.StreamResponse(
            headers={"Content-Type": "text/event-stream", "X-Accel-Buffering": "no", **HEADERS}
        )
        await response.prepare(request)
        client = self.hub.connect()
        try:
            await response.write(b"retry: 2000\n\n")
            while True:
                try:
                    message = await asyncio.wait_for(client.queue.get(), KEEPALIVE_S)
                except TimeoutError:
                    message = b": keep-alive\n\n"
                if message is None:  # the server is stopping
                    break
                await asyncio.wait_for(response.write(message), WRITE_TIMEOUT_S)
        except (ConnectionError, TimeoutError):
            pass  # the page went away, or stopped reading
        finally:
            self.hub.disconnect(client)
        return response


def _bound_port(runner: web.AppRunner, asked: int) -> int:
    """The port actually bound (``asked`` may be 0: any free one)."""
    for site in runner.sites:
        server = getattr(site, "_server", None)
        for sock in getattr(server, "sockets", None) or ():
            return int(sock.getsockname()[1])
    return asked


def _loopback_host(host: str) -> bool:
    """A ``Host`` header naming a loopback address or ``localhost``, with or without a port."""
    name = host.rsplit(":", 1)[0] if host.count(":") == 1 or host.startswith("[") else host
    name = name.strip("[]").lower()
    if name == "localhost":
        return True
    try:
        return ipaddress.ip_address(name).is_loopback
    except ValueError:
        return False
