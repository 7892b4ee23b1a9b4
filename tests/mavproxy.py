"""MAVProxy (mavproxy.py) driven through its console, for tests against real GCS software."""

from __future__ import annotations

import asyncio
import sys
from pathlib import Path


async def start_mavproxy(port: int, sysid: int, state_dir: Path) -> asyncio.subprocess.Process:
    """MAVProxy listening on a loopback port for the sim, talking to one vehicle as 250."""
    return await asyncio.create_subprocess_exec(
        sys.executable, "-m", "MAVProxy.mavproxy", f"--master=udpin:127.0.0.1:{port}",
        f"--target-system={sysid}", "--target-component=1", "--source-system=250",
        f"--state-basedir={state_dir}", stdin=asyncio.subprocess.PIPE,
        stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.STDOUT,
    )  # fmt: skip


class MavProxy:
    """mavproxy.py driven through its console (stdin), its answers read from stdout."""

    def __init__(self, proc: asyncio.subprocess.Process) -> None:
        self.proc = proc
        self.seen: list[str] = []

    async def command(self, text: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(text.encode() + b"\n")
        await self.proc.stdin.drain()

    async def wait_for(self, needle: str, timeout: float = 10.0) -> str:
        assert self.proc.stdout is not None
        async with asyncio.timeout(timeout):
            while True:
                line = (await self.proc.stdout.readline()).decode(errors="replace")
                if not line:
                    raise EOFError(f"mavproxy exited; last lines: {self.seen[-10:]}")
                self.seen.append(line.rstrip())
                if needle in line:
                    return line
