"""The control socket: a local AF_UNIX stream socket, owner-only, one JSON request per line.

Request ``{"request": "status"}`` or ``{"request": "missions"}``; the answer is one JSON line, and
anything else (not JSON, not an object, an unknown name, a line over 4 KiB, a handler failure) is
answered ``{"error": ...}``. Only the owner gets in, twice over: the socket file is created with
mode 0600 (umask around bind, so it never exists with wider rights), and the peer's uid
(SO_PEERCRED) must be ours, so a later chmod of the file does not open it. The file is removed on
stop. A stale file left by a crashed daemon is replaced; a live one is an error, so two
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
import struct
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
        self.refused = 0  # clients of another uid
        self.malformed = 0  # requests answered with an error

    async def start(self) -> None:
        sock = _bind_owner_only(self.path)
        self._server = await asyncio.start_unix_server(
            self._serve, sock=sock, limit=MAX_REQUEST_BYTES
        )

    async def _serve(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        try:
            uid = peer_uid(writer.get_extra_info("socket"))
            answer = await self._read_and_answer(reader, allowed=uid == os.geteuid())
            if uid != os.geteuid():
                log.warning("control socket: refused a client with uid %s", uid)
            writer.write(json.dumps(answer, separators=(",", ":")).encode() + b"\n")
            await writer.drain()
        except (TimeoutError, ConnectionError):
            pass  # a client that hangs up or never asks gets nothing; the daemon goes on
        finally:
            writer.close()
            with contextlib.suppress(ConnectionError):
                await writer.wait_closed()

    async def _read_and_answer(self, reader: asyncio.StreamReader, allowed: bool) -> dict[str, Any]:
        # The request is read even from a refused client: closing with unread data would reset
        # the connection and the client would never see why.
        try:
            line = await asyncio.wait_for(reader.readline(), 5.0)
        except ValueError:  # asyncio's LimitOverrunError: no newline within the limit
            line = None
        if not allowed:
            self.refused += 1
            return {"error": "permission denied: not the daemon's user"}
        if line is None:
            self.malformed += 1
            return {"error": f"request longer than {MAX_REQUEST_BYTES} bytes"}
        return self._answer(line)

    def _answer(self, line: bytes) -> dict[str, Any]:
        try:
            request = json.loads(line)
            name = request["request"]
            handler = self._handlers[name]
        except (ValueError, KeyError, TypeError):
            self.malformed += 1
            return {"error": f'expected one of {sorted(self._handlers)} as {{"request": NAME}}'}
        try:
            return {"ok": True, "data": handler()}
        except Exception as exc:  # a bug in a handler must not end the daemon
            log.exception("control socket: %s failed", name)
            return {"error": f"{name} failed: {type(exc).__name__}"}

    async def stop(self) -> None:
        if self._server is not None:
            self._server.close()
            await self._server.wait_closed()
            self._server = None
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()


def peer_uid(sock: socket.socket | None) -> int | None:
    """The uid of the process at the other end of an AF_UNIX socket (Linux SO_PEERCRED)."""
    if sock is None or not hasattr(socket, "SO_PEERCRED"):
        return None
    creds = sock.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED, struct.calcsize("3i"))
    _pid, uid, _gid = struct.unpack("3i", creds)
    return int(uid)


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
