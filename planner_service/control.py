"""The control socket: a local AF_UNIX stream socket, owner-only, one JSON request per line.

Request ``{"request": "status"}`` or ``{"request": "missions"}``; the answer is one JSON line. The
socket file is created with mode 0600 (umask around bind, so it never exists with wider rights) and
removed on stop. A stale file left by a crashed daemon is replaced; a live one is an error, so two
daemons never share a socket.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import os
import socket
import stat
from collections.abc import Callable
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

MAX_REQUEST_BYTES = 4096
Handler = Callable[[], Any]


class ControlError(RuntimeError):
    pass


class ControlServer:
    def __init__(self, path: Path, handlers: dict[str, Handler]) -> None:
        self.path = path
        self._handlers = handlers
        self._server: asyncio.Server | None = None

    async def start(self) -> None:
        sock = _bind_owner_only(self.path)
        self._server = await asyncio.start_unix_server(
            self._serve, sock=sock, limit=MAX_REQUEST_BYTES
        )

    async def _serve(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        try:
            line = await asyncio.wait_for(reader.readline(), 5.0)
            answer = self._answer(line)
            writer.write(json.dumps(answer, separators=(",", ":")).encode() + b"\n")
            await writer.drain()
        except (TimeoutError, ConnectionError, ValueError):
            pass  # a client that hangs up or sends junk gets nothing; the daemon goes on
        finally:
            writer.close()
            with contextlib.suppress(ConnectionError):
                await writer.wait_closed()

    def _answer(self, line: bytes) -> dict[str, Any]:
        try:
            request = json.loads(line)
            name = request["request"]
            handler = self._handlers[name]
        except (ValueError, KeyError, TypeError):
            return {"error": f'expected one of {sorted(self._handlers)} as {{"request": NAME}}'}
        return {"ok": True, "data": handler()}

    async def stop(self) -> None:
        if self._server is not None:
            self._server.close()
            await self._server.wait_closed()
            self._server = None
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()


def _bind_owner_only(path: Path) -> socket.socket:
    if path.exists() or path.is_symlink():
        if not stat.S_ISSOCK(path.lstat().st_mode):
            raise ControlError(f"{path} exists and is not a socket")
        if _is_live(path):
            raise ControlError(f"{path}: another planner-service is running")
        path.unlink()  # left by a daemon that crashed
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    old = os.umask(0o177)
    try:
        sock.bind(str(path))
    except OSError as exc:
        sock.close()
        raise ControlError(f"{path}: cannot bind: {exc.strerror or exc}") from exc
    finally:
        os.umask(old)
    sock.listen(8)
    sock.setblocking(False)
    return sock


def _is_live(path: Path) -> bool:
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
        try:
            s.connect(str(path))
        except OSError:
            return False
    return True


def request(path: Path, name: str, timeout: float = 5.0) -> Any:
    """Ask the daemon (blocking; for the CLI). Raises ControlError with a readable reason."""
    try:
        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
            s.settimeout(timeout)
            s.connect(str(path))
            s.sendall(json.dumps({"request": name}).encode() + b"\n")
            chunks = []
            while chunk := s.recv(65536):
                chunks.append(chunk)
    except OSError as exc:
        raise ControlError(f"{path}: {exc.strerror or exc} (is planner-service running?)") from exc
    try:
        answer = json.loads(b"".join(chunks))
    except ValueError as exc:
        raise ControlError(f"{path}: not a JSON answer") from exc
    if not answer.get("ok"):
        raise ControlError(f"{path}: {answer.get('error', 'request failed')}")
    return answer["data"]
