"""A page's worth of load without a browser: reads the live map's event stream until stopped.

    python -m bench.sse_client URL

Reads ``URL/events`` as a browser's EventSource would (a separate process, as a browser is) and,
on SIGTERM or the end of the stream, prints how many cycle messages and bytes it received.
"""

from __future__ import annotations

import signal
import sys
import urllib.request
from types import FrameType


def main(argv: list[str] | None = None) -> int:
    url = (argv if argv is not None else sys.argv[1:])[0].rstrip("/") + "/events"
    counts = {"messages": 0, "bytes": 0}

    def report(signum: int | None = None, frame: FrameType | None = None) -> None:
        print(f"{counts['messages']} {counts['bytes']}", flush=True)
        raise SystemExit(0)

    signal.signal(signal.SIGTERM, report)
    with urllib.request.urlopen(url, timeout=60) as stream:
        for line in stream:
            counts["bytes"] += len(line)
            if line.startswith(b"event: cycle"):
                counts["messages"] += 1
    report()
    return 0


if __name__ == "__main__":
    sys.exit(main())
