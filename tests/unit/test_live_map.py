"""The live map without a browser: the ``web:`` section, the hub's cost rules, the HTTP server."""

from __future__ import annotations

import asyncio
import json
import shutil
import socket
import time
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import aiohttp
import pytest

from planner_service.config import WebConfig, load_config
from planner_service.demo import config_for
from planner_service.mavlink.tracks import SnapshotReport
from planner_service.planning.cost import PlanBreakdown
from planner_service.planning.rhc import CyclePlan, UavPlan
from planner_service.planning.snapshot import Snapshot
from planner_service.service import CycleMetrics, CycleRecord
from planner_service.uploader import UploadOutcome
from planner_service.web.hub import CLIENT_QUEUE, LiveHub
from planner_service.web.server import LiveMapServer
from swarm_common.scenario import Scenario
from swarm_common.yamlfields import ConfigError
from tests.conftest import ROOT

# --- the web: section ----------------------------------------------------------------------


def _config_with(tmp_path: Path, web: str) -> Path:
    for name in ("planner.yaml", "scenario-paper.yaml"):
        shutil.copy(ROOT / "config" / name, tmp_path / name)
    path = tmp_path / "planner.yaml"
    path.write_text(path.read_text() + "\n" + web + "\n")
    return path


def test_no_web_section_means_no_live_map() -> None:
    assert load_config(ROOT / "config" / "planner.yaml").web is None


@pytest.mark.parametrize(
    ("web", "expected"),
    [
        ("web: {}", WebConfig("127.0.0.1", 8470)),
        ('web: {listen: "127.0.0.1:9000"}', WebConfig("127.0.0.1", 9000)),
        ('web: {listen: "localhost:0"}', WebConfig("127.0.0.1", 0)),
        ('web: {listen: "[::1]:8470"}', WebConfig("::1", 8470)),
        ('web: {listen: "0.0.0.0:8470", allow_remote: true}', WebConfig("0.0.0.0", 8470, True)),
    ],
)
def test_web_section(tmp_path: Path, web: str, expected: WebConfig) -> None:
    assert load_config(_config_with(tmp_path, web)).web == expected


@pytest.mark.parametrize(
    ("web", "key", "reason"),
    [
        ('web: {listen: "0.0.0.0:8470"}', "web.listen", "not a loopback address"),
        ('web: {listen: "192.168.1.5:8470"}', "web.listen", "allow_remote"),
        ('web: {listen: "127.0.0.1:99999"}', "web.listen", "0..65535"),
        ('web: {listen: "127.0.0.1"}', "web.listen", "HOST:PORT"),
        ('web: {listen: "example.org:80", allow_remote: true}', "web.listen", "not an IP"),
        ("web: {allow_remote: yes please}", "web.allow_remote", "true or false"),
        ("web: {port: 8470}", "web.port", "unknown key"),
        ("web:", "web", "required"),  # an empty section: say what to put there
    ],
)
def test_bad_web_section_names_the_key(tmp_path: Path, web: str, key: str, reason: str) -> None:
    with pytest.raises(ConfigError) as err:
        load_config(_config_with(tmp_path, web))
    assert key in str(err.value) and reason in str(err.value), str(err.value)


# --- the hub: what a cycle costs with and without pages ------------------------------------


def _fake_service(paper: Scenario) -> Any:
    """What the hub reads of a ``Service``: its configuration, uploaders and strikes."""
    config = config_for(paper, 14550, Path("/nonexistent.sock"), speed=1.0, profile="px4", seed=1)
    uploaders = {u.id: SimpleNamespace(held=None, busy=False) for u in config.own}
    return SimpleNamespace(config=config, uploaders=uploaders, strikes_seen={}, observers=[])


def _record(k: int, snap: Snapshot, done: tuple[str, ...] = ()) -> CycleRecord:
    plans = tuple(
        UavPlan(u.id, tuple((u.x_km + i, u.y_km + i) for i in range(1, 5))) for u in snap.own
    )
    breakdown = PlanBreakdown(
        cost=1.5, violation=0.0, tiers=(0.0,) * 5, yaw_cost=0.1, length_cost=0.2,
        threat_cost=0.3, separation_cost=0.4, violations={}, max_yaw_deg=20.0,
        max_sweep_deg=10.0, min_segment_km=1.0, min_threat_distance_km=4.0,
        min_separation_km=float("inf"), max_abs_coordinate_km=9.0,
    )  # fmt: skip
    metrics = CycleMetrics(
        cycle=k, t_s=float(k), started_unix=time.time(), plan_ms=30.0, upload_ms=12.0,
        planned=4, uploaded=3, unchanged=0, pending=1, failed=0, retries=0, bytes_sent=100,
        overrun_ms=0.0, feasible=True, cost=1.5, violation=0.0, done=done, silent=(),
        coasting=(), lost=(), operator=(),
    )  # fmt: skip
    outcomes = tuple(UploadOutcome(p.id, "accepted") for p in plans[:3])
    snap = replace(snap, t_s=float(k))
    return CycleRecord(
        metrics, snap, CyclePlan(float(k), plans, None, breakdown), SnapshotReport((), (), (), ()),
        outcomes,
    )  # fmt: skip


def _data(message: bytes | None) -> dict[str, Any]:
    assert message is not None
    head, _, data = message.decode().partition("\ndata: ")
    assert head.startswith("id: ") and "event: cycle" in head and data.endswith("\n\n")
    return dict(json.loads(data))


async def test_no_page_connected_builds_nothing(paper: Scenario, snapshot0: Snapshot) -> None:
    hub = LiveHub(_fake_service(paper))
    for k in range(50):
        hub.observe(_record(k, snapshot0))
    await asyncio.sleep(0)
    assert hub.built == 0  # nothing serialised per cycle
    assert len(hub.history) == 50  # only references kept, for a page opened later


async def test_a_late_page_gets_the_current_state_at_once(
    paper: Scenario, snapshot0: Snapshot
) -> None:
    hub = LiveHub(_fake_service(paper))
    for k in range(5):
        hub.observe(_record(k, snapshot0))
    client = hub.connect()
    state = _data(client.queue.get_nowait())
    assert state["cycle"] == 4 and hub.built == 1
    assert {a["id"] for a in state["own"]} == {"UAV0", "UAV1", "UAV2", "UAV3"}
    assert len(state["enemies"]) == 4 and all(len(a["trail"]) == 5 for a in state["own"])
    assert [p["id"] for p in state["plans"]] == ["UAV0", "UAV1", "UAV2", "UAV3"]
    assert all(len(p["waypoints"]) == 4 and p["source"] == "planned" for p in state["plans"])
    assert state["uploads"] == {
        "UAV0": "accepted", "UAV1": "accepted", "UAV2": "accepted", "UAV3": "unchanged"
    }  # fmt: skip
    # Threat margin: closest approach minus the threat radius; no separation pair in range.
    assert state["margins"] == {"threat_km": 1.0, "separation_km": None, "turn_deg": 10.0}
    assert len(state["history"]) == 5
    own = state["own"][0]
    assert 47.0 < own["lat_deg"] < 48.0 and 8.0 < own["lon_deg"] < 9.0
    assert 0.0 <= own["heading_deg"] < 360.0


async def test_one_build_per_cycle_shared_by_every_page(
    paper: Scenario, snapshot0: Snapshot
) -> None:
    hub = LiveHub(_fake_service(paper))
    pages = [hub.connect() for _ in range(5)]
    for k in range(3):
        hub.observe(_record(k, snapshot0))
        await asyncio.sleep(0)  # the message is built on the loop's next turn
    assert hub.built == 3
    messages = [p.queue.get_nowait() for p in pages]
    assert all(m is messages[0] for m in messages)  # the same bytes, not copies


async def test_a_slow_page_keeps_only_the_latest_states(
    paper: Scenario, snapshot0: Snapshot
) -> None:
    hub = LiveHub(_fake_service(paper))
    slow = hub.connect()
    for k in range(20):
        hub.observe(_record(k, snapshot0))
        await asyncio.sleep(0)
    assert slow.queue.qsize() == CLIENT_QUEUE and slow.dropped == 20 - CLIENT_QUEUE
    last = [_data(slow.queue.get_nowait())["cycle"] for _ in range(CLIENT_QUEUE)]
    assert last == list(range(20 - CLIENT_QUEUE, 20))


async def test_strikes_are_events(paper: Scenario, snapshot0: Snapshot) -> None:
    service = _fake_service(paper)
    hub = LiveHub(service)
    hub.observe(_record(0, snapshot0))
    service.strikes_seen["UAV2"] = 0.7
    hub.observe(_record(1, snapshot0, done=("UAV2",)))
    hub.observe(_record(2, snapshot0, done=("UAV2",)))
    events = _data(hub.current_message())["events"]
    assert events == [{"t_s": 0.7, "kind": "strike", "id": "UAV2"}]


# --- the HTTP server ------------------------------------------------------------------------


async def _serving(paper: Scenario, snapshot0: Snapshot) -> tuple[LiveMapServer, Any]:
    service = _fake_service(paper)
    server = LiveMapServer(service, WebConfig(port=0))
    await server.start()
    assert server.hub.observe in service.observers
    return server, service


async def test_server_serves_the_page_and_nothing_that_writes(
    paper: Scenario, snapshot0: Snapshot
) -> None:
    server, service = await _serving(paper, snapshot0)
    try:
        async with aiohttp.ClientSession() as http:
            async with http.get(server.url) as r:
                page = await r.text()
                assert r.status == 200 and "data-cycle" in page
                assert "default-src 'self'" in r.headers["Content-Security-Policy"]
                assert "http" not in page.replace(  # nothing from elsewhere
                    "http://www.w3.org/2000/svg", ""
                )
            for path, kind in [("favicon.ico", "image/svg+xml"), ("static/map.js", "javascript"),
                               ("static/style.css", "text/css")]:  # fmt: skip
                async with http.get(server.url + path) as r:
                    assert r.status == 200 and kind in r.headers["Content-Type"], path
            async with http.get(server.url + "state") as r:
                assert (await r.json()) == {"cycle": None}
            for method in ("POST", "PUT", "DELETE", "PATCH"):
                for path in ("", "state", "events"):
                    async with http.request(method, server.url + path) as r:
                        assert r.status == 405, (method, path)
            async with http.get(server.url + "static/../view.py") as r:
                assert r.status in (403, 404)
            async with http.get(server.url, headers={"Host": "evil.example:8470"}) as r:
                assert r.status == 421  # DNS rebinding: a loopback server answers loopback names
    finally:
        await server.stop()
    assert server.hub.observe not in service.observers


@pytest.mark.serial
async def test_event_stream_pushes_each_cycle_and_ends_on_stop(
    paper: Scenario, snapshot0: Snapshot
) -> None:
    server, service = await _serving(paper, snapshot0)
    service.observers[0](_record(0, snapshot0))
    try:
        async with aiohttp.ClientSession() as http, http.get(server.url + "events") as r:
            assert r.headers["Content-Type"].startswith("text/event-stream")
            got = await _read_events(r, 1)
            assert got == [0]  # the current state at once
            for k in (1, 2):
                service.observers[0](_record(k, snapshot0))
                await asyncio.sleep(0)  # two in one turn of the loop would be sent as one
            assert await _read_events(r, 2) == [1, 2]
            started = time.monotonic()
            await server.stop()  # with the page still connected
            assert time.monotonic() - started < 2.0
    finally:
        await server.stop()


async def _read_events(response: aiohttp.ClientResponse, n: int) -> list[int]:
    cycles: list[int] = []
    async with asyncio.timeout(5.0):
        while len(cycles) < n:
            line = (await response.content.readline()).decode()
            if line.startswith("data: "):
                cycles.append(int(json.loads(line[len("data: ") :])["cycle"]))
    return cycles


async def test_a_port_in_use_is_an_oserror(paper: Scenario, snapshot0: Snapshot) -> None:
    server, _ = await _serving(paper, snapshot0)
    try:
        other = LiveMapServer(_fake_service(paper), WebConfig(port=server.port or 0))
        with pytest.raises(OSError):
            await other.start()
    finally:
        await server.stop()


def test_a_missing_browser_says_how_to_install_it(monkeypatch: pytest.MonkeyPatch) -> None:
    from bench import browser

    monkeypatch.setattr(browser, "CHROMIUM", "/nonexistent/chromium")
    monkeypatch.setattr(browser.shutil, "which", lambda name: None)
    with pytest.raises(browser.BrowserMissing) as err, browser.headless_chromium():
        pass
    assert "apt-get install -y chromium chromium-driver" in str(err.value)


# Each cycle's event carries the history so far, so the loop's work per cycle grows until the
# page is dropped; beside another test's load the drop came later and one cycle cost 0.53 s of
# the loop thread's CPU: run alone (Makefile, test).
@pytest.mark.serial
async def test_a_page_that_stops_reading_is_dropped_without_holding_the_loop(
    paper: Scenario, snapshot0: Snapshot, monkeypatch: pytest.MonkeyPatch
) -> None:
    from planner_service.web import server as server_module

    monkeypatch.setattr(server_module, "WRITE_TIMEOUT_S", 0.5)
    server, service = await _serving(paper, snapshot0)
    loop = asyncio.get_running_loop()
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # before connecting: a small window
    sock.setblocking(False)
    try:
        await loop.sock_connect(sock, ("127.0.0.1", server.port))
        await loop.sock_sendall(sock, b"GET /events HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
        while not server.hub.clients:
            await asyncio.sleep(0.01)
        (page,) = server.hub.clients
        worst, k = 0.0, 0
        deadline = time.monotonic() + 60.0
        while server.hub.clients:  # megabytes of state for a page that never reads
            assert time.monotonic() < deadline, "the page that does not read was never dropped"
            # CPU time of the loop's thread: what the page costs the loop, not what the other
            # processes of a loaded machine take from it (wall time failed under CI load).
            started = time.thread_time()
            service.observers[0](_record(k, snapshot0))
            await asyncio.sleep(0.002)
            worst = max(worst, time.thread_time() - started)
            assert page.queue.qsize() <= CLIENT_QUEUE
            k += 1
        assert page.dropped > 0 and worst < 0.5, (page.dropped, worst)
    finally:
        sock.close()
        await server.stop()
