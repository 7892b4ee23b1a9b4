"""The control socket: owner only (file mode and peer uid), an error answer for bad requests."""

from __future__ import annotations

import asyncio
import json
import os
import socket
import stat
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

import pytest

from planner_service.control import MAX_REQUEST_BYTES, ControlServer

NOBODY = 65534


@asynccontextmanager
async def server(path: Path) -> AsyncIterator[ControlServer]:
    def boom() -> Any:
        raise RuntimeError("handler bug")

    s = ControlServer(path, {"status": lambda: {"up": True}, "boom": boom})
    await s.start()
    try:
        yield s
    finally:
        await s.stop()


def ask_raw(path: Path, data: bytes) -> dict[str, Any]:
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
        s.settimeout(5.0)
        s.connect(str(path))
        s.sendall(data)
        chunks = []
        while chunk := s.recv(65536):
            chunks.append(chunk)
    answer: dict[str, Any] = json.loads(b"".join(chunks))
    return answer


BAD_REQUESTS = [
    b"not json\n",
    b"\xff\xfe\n",
    b"[]\n",
    b'"status"\n',
    b"42\n",
    b"{}\n",
    b'{"request": "shutdown"}\n',
    b'{"request": ["status"]}\n',
    b'{"request": {"a": 1}}\n',
    b"\n",
    b"x" * (MAX_REQUEST_BYTES + 10) + b"\n",
]


async def test_malformed_requests_get_an_error(short_dir: Path) -> None:
    path = short_dir / "c.sock"
    async with server(path) as srv:
        assert stat.S_IMODE(path.stat().st_mode) == 0o600
        for data in BAD_REQUESTS:
            answer = await asyncio.to_thread(ask_raw, path, data)
            assert "error" in answer and "ok" not in answer, data[:40]
        assert srv.malformed == len(BAD_REQUESTS)
        answer = await asyncio.to_thread(ask_raw, path, b'{"request": "boom"}\n')
        assert answer == {"error": "boom failed: RuntimeError"}
        # Still serving after all that.
        ok = await asyncio.to_thread(ask_raw, path, b'{"request": "status"}\n')
        assert ok == {"ok": True, "data": {"up": True}}


def _connect_as(uid: int, path: Path) -> int:
    """Fork; the child drops to ``uid`` and asks for status. Its exit code says what happened:
    0 answered ok, 3 answered with an error, 4 connection refused by the file mode."""
    pid = os.fork()
    if pid == 0:  # pragma: no cover - child
        code = 1
        try:
            os.setgid(uid)
            os.setuid(uid)
            try:
                answer = ask_raw(path, b'{"request": "status"}\n')
                code = 0 if answer.get("ok") else 3
            except PermissionError:
                code = 4
        finally:
            os._exit(code)
    _, status = os.waitpid(pid, 0)
    return os.waitstatus_to_exitcode(status)


@pytest.mark.skipif(os.geteuid() != 0, reason="needs root to act as another user")
async def test_only_the_owner_gets_in(short_dir: Path) -> None:
    path = short_dir / "c.sock"
    short_dir.chmod(0o755)  # the directory is not what keeps others out
    async with server(path) as srv:
        assert await asyncio.to_thread(_connect_as, NOBODY, path) == 4  # mode 0600
        path.chmod(0o666)  # an operator's mistake: the uid check still refuses
        assert await asyncio.to_thread(_connect_as, NOBODY, path) == 3
        assert srv.refused == 1
        ok = await asyncio.to_thread(ask_raw, path, b'{"request": "status"}\n')
        assert ok["ok"]
