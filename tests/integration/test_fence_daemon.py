"""The daemon reads each vehicle's geofence: loaded with MAVProxy (`fence load`), read back over
the mission protocol into the snapshot's airspaces; a read that times out is counted, retried with
backoff, and shown in status, and a vehicle whose fence was never read is not commanded."""

from __future__ import annotations

import asyncio
import contextlib
import socket
from collections.abc import AsyncIterator
from pathlib import Path

import pytest

from planner_service.config import Endpoint, FenceConfig, Identity, LinkConfig
from planner_service.demo import free_udp_port
from planner_service.fence_watch import FenceWatch
from planner_service.mavlink.link import Link
from planner_service.mavlink.mission_client import MissionClient
from planner_service.status_view import fence_lines
from swarm_common import fence
from swarm_common.fence import FenceItem, fence_items
from swarm_common.mavlink import Decoder, Encoder, mavlink2
from swarm_common.scenario import GeoOrigin, load_scenario
from swarm_common.zones import Airspace, CircleZone, PolygonZone
from tests.integration.inprocess import sim_and_service, wait_for
from tests.mavproxy import MavProxy, start_mavproxy

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "config" / "scenario-paper.yaml"
INCLUDE = PolygonZone(((-11.0, -11.0), (11.0, -11.0), (11.0, 11.0), (-11.0, 11.0)), inclusion=True)
EXCLUDE = PolygonZone(((-1.5, -1.0), (1.5, -1.0), (0.0, 1.5)))
FAST = FenceConfig(refresh_s=1.0, retry_min_s=0.3, retry_max_s=1.0)


def wpl(items: list[FenceItem]) -> str:
    """A QGC WPL 110 file of fence items, as MAVProxy's `fence save` writes one."""
    lines = ["QGC WPL 110"]
    for i in items:
        lines.append("\t".join(str(v) for v in (
            i.seq, 0, 0, i.command, f"{i.param1:.6f}", "0.000000", "0.000000", "0.000000",
            f"{i.x / 1e7:.8f}", f"{i.y / 1e7:.8f}", "0.000000", 1,
        )))  # fmt: skip
    return "\n".join(lines) + "\n"


def assert_zones_close(got: Airspace, want: Airspace, tol_km: float = 2e-4) -> None:
    assert len(got.zones) == len(want.zones)
    for a, b in zip(got.zones, want.zones, strict=True):
        assert type(a) is type(b) and a.inclusion == b.inclusion
        if isinstance(a, PolygonZone) and isinstance(b, PolygonZone):
            for p, q in zip(a.vertices_km, b.vertices_km, strict=True):
                assert p == pytest.approx(q, abs=tol_km)


async def until_ok(mp: MavProxy, command: str, ok: str, timeout: float = 30.0) -> str:
    """Send ``command`` until MAVProxy prints ``ok``: a vehicle busy with the daemon's upload
    answers another GCS's transfer MAV_MISSION_DENIED (one transfer at a time), and MAVProxy
    does not retry by itself."""
    async with asyncio.timeout(timeout):
        while True:
            await mp.command(command)
            while True:
                line = await mp.wait_for("", timeout)
                if ok in line:
                    return line
                if "DENIED" in line:
                    await asyncio.sleep(0.3)
                    break


async def load_fence(mp: MavProxy, path: Path) -> None:
    await until_ok(mp, f"fence load {path}", "TYPE_FENCE: ACCEPTED")


async def load_fence_with_mavproxy(port: int, sysid: int, path: Path, work: Path) -> str:
    """`fence load FILE`, then `fence list`: what MAVProxy downloaded (its saved file)."""
    proc = await start_mavproxy(port, sysid, work)
    mp = MavProxy(proc)
    try:
        await mp.wait_for("ARMED", 20)
        await load_fence(mp, path)
        line = await until_ok(mp, "fence list", "Saved fence items to")
        return Path(line.split(" to ", 1)[1].strip()).read_text()
    finally:
        proc.kill()
        await proc.wait()


@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
async def test_mavproxy_fence_reaches_the_snapshot(short_dir: Path, profile: str) -> None:
    scenario = load_scenario(PAPER)
    airspace = Airspace((INCLUDE, EXCLUDE))
    path = short_dir / "fence.txt"
    path.write_text(wpl(fence_items(airspace, scenario.origin, (0.0, -9.0))))
    mp_port = free_udp_port()
    async with sim_and_service(
        short_dir, PAPER, profile=profile, extra_ports=(mp_port,), fence=FAST
    ) as (sim, service, _):
        watch = service.fences["UAV0"]
        await wait_for(lambda: watch.state == "none", 20.0)  # the sim starts without a fence
        listed = await load_fence_with_mavproxy(mp_port, 1, path, short_dir)
        # MAVProxy's `fence list` reads back what it loaded (the vehicle's frame: ArduPilot's
        # GLOBAL, PX4's GLOBAL_INT): the same commands and vertex counts, in the same order.
        sent = [line.split("\t") for line in path.read_text().splitlines()[1:]]
        got = [line.split("\t") for line in listed.splitlines()[1:]]
        assert [(r[3], float(r[4])) for r in got] == [(r[3], float(r[4])) for r in sent]
        vehicle = sim.vehicles[0]
        await wait_for(lambda: bool(vehicle.missions.fence), 10.0)
        await wait_for(lambda: watch.state == "zones", 10.0)  # the next periodic read
        held = vehicle.fence_airspace()
        assert_zones_close(held, airspace)
        snap = service.take_snapshot()
        u0 = next(u for u in snap.own if u.id == "UAV0")
        # The fence is the UAV's last airspace (after the scenario's no-fly zones, if any).
        assert u0.airspaces[-1:] == vehicle.fence_airspaces()
        assert_zones_close(u0.airspaces[-1], airspace)
        assert watch.counters.changes == 1
        status = service.status()["fences"]["UAV0"]
        assert status["state"] == "2 zones" and status["inclusions"] == 1
        assert status["exclusions"] == 1 and status["timeouts"] == 0
        # The other vehicles hold no fence, and are still held to nothing.
        assert service.fences["UAV1"].state == "none"
        u1 = next(u for u in snap.own if u.id == "UAV1")
        assert u1.airspaces == ()
        # The fence went beside the mission: the vehicle holds the daemon's last mission. (An
        # upload may have been DENIED while MAVProxy's transfer ran: one transfer at a time.)
        up = service.uploaders["UAV0"]

        def holds_ours() -> bool:
            held = up.held
            stored = [(it.x, it.y) for it in vehicle.missions.items]
            return held is not None and stored == [(it.x, it.y) for it in held.items]

        await wait_for(holds_ours, 10.0)


class SilentVehicle:
    """A vehicle on a real loopback socket: HEARTBEATs, and fence answers only when told."""

    def __init__(self, daemon_port: int, sysid: int = 7) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.daemon = ("127.0.0.1", daemon_port)
        self.encoder = Encoder(sysid, 1)
        self.decoder = Decoder()
        self.answer = False
        self.unsupported = False  # answer MISSION_ACK UNSUPPORTED: no fence support at all
        self.count = 0  # the MISSION_COUNT it answers
        self.requests = 0

    def send(self, msg: mavlink2.MAVLink_message) -> None:
        self.sock.sendto(self.encoder.encode(msg), self.daemon)

    async def run(self) -> None:
        heartbeat = mavlink2.MAVLink_heartbeat_message(1, 12, 0, 0, 4, 3)
        while True:
            self.send(heartbeat)
            await asyncio.sleep(0.05)
            while True:
                try:
                    data = self.sock.recv(2048)
                except BlockingIOError:
                    break
                for msg in self.decoder.decode(data):
                    if msg.get_type() == "MISSION_REQUEST_LIST":
                        self.requests += 1
                        if self.unsupported:
                            self.send(mavlink2.MAVLink_mission_ack_message(
                                245, 190, mavlink2.MAV_MISSION_UNSUPPORTED, 1))  # fmt: skip
                        elif self.answer:
                            count = mavlink2.MAVLink_mission_count_message(245, 190, self.count, 1)
                            self.send(count)


@contextlib.asynccontextmanager
async def watched_vehicle(
    settings: FenceConfig, mission_timeout_s: float, **behaviour: object
) -> AsyncIterator[tuple[SilentVehicle, FenceWatch]]:
    """A FenceWatch on a SilentVehicle (``behaviour``: its attributes) over a real link, all
    stopped and closed on the way out."""
    port = free_udp_port()
    link = Link((Endpoint("udpin", "127.0.0.1", port),), Identity())
    await link.open()
    vehicle = SilentVehicle(port)
    for name, value in behaviour.items():
        setattr(vehicle, name, value)
    fake = asyncio.create_task(vehicle.run())
    timing = LinkConfig(Endpoint("udpin", "127.0.0.1", port), mission_timeout_s, 0.1, 1)
    client = MissionClient(link, 7, 1, timing)
    watch = FenceWatch(
        "UAV7", client, asyncio.Lock(), GeoOrigin(47.4, 8.5, 0.0), settings,
        heard=lambda: 7 in link.systems, autopilot=lambda: 12,
    )  # fmt: skip
    try:
        with client:
            watch.start()
            yield vehicle, watch
    finally:
        await watch.stop()
        fake.cancel()
        await asyncio.gather(fake, return_exceptions=True)
        vehicle.sock.close()
        await link.aclose()


async def test_fence_read_timeout_is_counted_retried_and_shown() -> None:
    settings = FenceConfig(refresh_s=0.5, retry_min_s=0.2, retry_max_s=0.4)
    async with watched_vehicle(settings, 0.15) as (vehicle, watch):
        await wait_for(lambda: watch.counters.timeouts >= 3, 10.0)
        assert watch.state == "unknown" and not watch.known and watch.airspaces() == ()
        s = watch.status(0.0)
        assert s["state"] == "unknown" and s["age_s"] is None and s["failures_in_row"] >= 3
        assert "timeout" in s["last_error"]
        assert vehicle.requests >= 2 * 3  # each read: the request and its one retry
        text = "\n".join(fence_lines({watch.uav_id: watch.status(0.0)}))
        assert "UAV7     unknown (not commanded until read), never read" in text
        vehicle.answer = True
        await wait_for(lambda: watch.state == "none", 5.0)
        assert watch.counters.reads >= 1
        # A count no autopilot stores is refused unread (no 60000 requests); fence kept.
        vehicle.count = 60000
        errors = watch.counters.errors
        await wait_for(lambda: watch.counters.errors > errors, 5.0)
        assert watch.state == "none" and "MISSION_COUNT 60000" in watch.last_error
        vehicle.count = 0
        # Silent again: the read fails, the last fence read is kept.
        vehicle.answer = False
        failed = watch.counters.timeouts
        await wait_for(lambda: watch.counters.timeouts > failed, 5.0)
        assert watch.state == "none" and watch.known


async def test_a_vehicle_without_fence_support_holds_none() -> None:
    """MAV_MISSION_UNSUPPORTED for the fence type (an autopilot built without fences): the
    vehicle enforces no zone, so its fence is known to be empty (counted), not unknown; any
    other refusal leaves it unknown."""
    async with watched_vehicle(FenceConfig(), 0.3, unsupported=True) as (_, watch):
        await wait_for(lambda: watch.known, 5.0)
        assert watch.state == "none" and watch.airspaces() == ()
        s = watch.status(0.0)
        assert s["unsupported"] == 1 and s["rejected"] == 0 and s["failures_in_row"] == 0


async def test_a_fence_read_gives_way_to_a_waiting_upload(short_dir: Path) -> None:
    """A read of a vehicle that does not answer would hold the transfer lock for its whole
    timeout and retries; a mission upload waiting for the lock makes it give way at once."""
    port = free_udp_port()
    link = Link((Endpoint("udpin", "127.0.0.1", port),), Identity())
    await link.open()
    vehicle = SilentVehicle(port)
    fake = asyncio.create_task(vehicle.run())
    timing = LinkConfig(Endpoint("udpin", "127.0.0.1", port), 1.0, 1.0, 5)  # 6 s to time out
    client = MissionClient(link, 7, 1, timing)
    lock = asyncio.Lock()
    waiting = False
    watch = FenceWatch(
        "UAV7", client, lock, GeoOrigin(47.4, 8.5, 0.0), FenceConfig(), heard=lambda: True,
        autopilot=lambda: 12, upload_waiting=lambda: waiting,
    )  # fmt: skip
    try:
        with client:
            await wait_for(lambda: 7 in link.systems, 5.0)
            read = asyncio.create_task(watch.read_once())
            await asyncio.sleep(0.3)
            assert lock.locked() and not read.done()
            waiting = True
            t0 = asyncio.get_running_loop().time()
            assert await read is False
            assert asyncio.get_running_loop().time() - t0 < 0.5
            assert not lock.locked() and watch.counters.yielded == 1
            assert watch.counters.timeouts == 0 and watch.state == "unknown"
    finally:
        fake.cancel()
        await asyncio.gather(fake, return_exceptions=True)
        vehicle.sock.close()
        await link.aclose()


def test_unknown_fence_is_not_commanded_and_a_known_one_is_held_to(paper_config_service) -> None:  # type: ignore[no-untyped-def]
    service = paper_config_service
    snap = _snapshot_of(service)
    u0 = next(u for u in service._with_fences(snap).own if u.id == "UAV0")
    assert u0.operator_mode == "FENCE_UNKNOWN" and not u0.commanded
    disc = Airspace((CircleZone(0.0, 0.0, 1.0),))
    service.fences["UAV0"].fence = fence.Fence(disc)
    u0 = next(u for u in service._with_fences(snap).own if u.id == "UAV0")
    assert u0.operator_mode is None and u0.airspaces == (disc,)


@pytest.fixture
def paper_config_service(tmp_path: Path):  # type: ignore[no-untyped-def]
    from planner_service.demo import config_for
    from planner_service.service import Service

    config = config_for(load_scenario(PAPER), free_udp_port(), tmp_path / "c.sock", speed=1.0,
                        profile="px4", seed=1)  # fmt: skip
    return Service(config, control=False)


def _snapshot_of(service):  # type: ignore[no-untyped-def]
    from planner_service.planning.snapshot import OwnState, Snapshot

    own = tuple(OwnState(u.id, 0.0, 0.0, 0.0, u.target) for u in service.config.own)
    return Snapshot(0.0, own, ())


# --- end to end: MAVProxy fences every vehicle, the daemon plans inside them ---------------------

E2E_INCLUDE = PolygonZone(
    ((-10.6, -10.6), (10.6, -10.6), (10.6, 10.6), (-10.6, 10.6)), inclusion=True
)
# On UAV0's line from its start (-9.8, -9.8, heading 45 deg) toward the centre: it must turn off.
E2E_EXCLUDE = PolygonZone(((-6.3, -6.3), (-4.7, -6.3), (-4.7, -4.7), (-6.3, -4.7)))


async def test_planned_and_flown_stay_inside_the_fence(short_dir: Path) -> None:
    """Every vehicle holds an inclusion and an exclusion polygon loaded with MAVProxy; the
    daemon reads them, plans, and neither the missions it uploads nor the tracks flown enter
    the exclusion or leave the inclusion."""
    from planner_service.demo import config_for
    from planner_service.service import Service
    from sim.link import OutAddress
    from sim.profiles import PROFILES
    from sim.runner import Sim, SimConfig
    from swarm_common import zones

    speed = 2.0
    scenario = load_scenario(PAPER)
    airspace = Airspace((E2E_INCLUDE, E2E_EXCLUDE))
    path = short_dir / "fence.txt"
    path.write_text(wpl(fence_items(airspace, scenario.origin)))
    port, mp_port = free_udp_port(), free_udp_port()
    config = config_for(scenario, port, short_dir / "c.sock", speed=speed, profile="px4", seed=1)
    from dataclasses import replace

    service = Service(replace(config, fence=FAST), control=False)
    outs = (OutAddress("127.0.0.1", port), OutAddress("127.0.0.1", mp_port))
    truth = short_dir / "truth.jsonl"
    sim = Sim(SimConfig(scenario, outs, PROFILES["px4"], speed=speed, seed=1, truth_path=truth))
    stop = asyncio.Event()
    tasks: list[asyncio.Task[None]] = []
    flown: dict[str, list[tuple[float, float]]] = {v.uav.id: [] for v in sim.vehicles}
    planned: dict[str, set[tuple[tuple[float, float], ...]]] = {u: set() for u in flown}
    await service.start()  # the planner processes first (seconds), then the vehicles
    try:
        await sim.start()
        tasks.append(asyncio.create_task(sim.run(stop)))
        proc = await start_mavproxy(mp_port, 1, short_dir)
        mp = MavProxy(proc)
        try:
            await mp.wait_for("ARMED", 20)
            for v in sim.vehicles:
                await mp.command(f"set target_system {v.sysid}")
                await load_fence(mp, path)
        finally:
            proc.kill()
            await proc.wait()
        await wait_for(lambda: all(w.state == "zones" for w in service.fences.values()), 10.0)
        tasks.append(asyncio.create_task(service.run(stop)))
        deadline = asyncio.get_running_loop().time() + 40.0
        u0 = sim.vehicles[0].uav
        while asyncio.get_running_loop().time() < deadline and u0.x_km < -3.0 and u0.alive:
            for v in sim.vehicles:
                flown[v.uav.id].append((v.uav.x_km, v.uav.y_km))
                held = service.uploaders[v.uav.id].held
                if held is not None:
                    planned[v.uav.id].add(held.waypoints_km)
            await asyncio.sleep(0.05)
        assert u0.x_km >= -3.0, "UAV0 never got past the exclusion zone"
    finally:
        stop.set()
        await asyncio.gather(*tasks, return_exceptions=True)
        sim.close()
        await service.stop()
    assert all(planned.values()), "a vehicle was never given a mission"
    for uid in flown:
        for wps in planned[uid]:
            for p in wps:
                assert zones.allowed(airspace, *p), f"{uid}: planned waypoint {p} not allowed"
        for p in flown[uid]:
            assert zones.allowed(airspace, *p), f"{uid}: flew through {p}"
    # The sim's referee, judging every tick against each vehicle's fence, agrees.
    assert sim.referee.violations.get("no_fly", 0) == 0, sim.referee.episodes
    clearances = sim.referee.zone_clearance_km
    assert {k.split(":")[0] for k in clearances} == set(flown), clearances
    assert min(clearances.values()) >= 0.0, clearances
    # The planner did have to turn UAV0 off its straight line through the zone.
    assert any(abs(x - y) > 0.5 for x, y in flown["UAV0"])
    # And the judge, from the truth log's fence events alone, finds the same.
    from sim.truth_judge import judge_truth

    judged = judge_truth(truth)
    assert judged.violations == sim.referee.violations and not judged.episodes
    assert judged.zone_clearance_km.keys() == clearances.keys()
    for zone, clear in clearances.items():
        assert judged.zone_clearance_km[zone] == pytest.approx(clear, abs=1e-5), zone


async def test_a_vehicle_that_lost_its_mission_has_its_fence_read_again(short_dir: Path) -> None:
    """No periodic re-read within the test (refresh_s 1 h): a vehicle reporting no mission (a
    reboot, a clear) makes the daemon read its fence again at once."""
    from sim.mission_items import MissionItem

    scenario = load_scenario(PAPER)
    settings = FenceConfig(refresh_s=3600.0, retry_min_s=0.3, retry_max_s=1.0)
    async with sim_and_service(short_dir, PAPER, fence=settings) as (sim, service, _):
        watch, up = service.fences["UAV0"], service.uploaders["UAV0"]
        await wait_for(lambda: watch.state == "none" and up.held is not None, 30.0)
        # The vehicle "reboots" with a fence loaded meanwhile: a new fence, no mission.
        server = sim.vehicles[0].missions
        items = fence_items(Airspace((INCLUDE,)), scenario.origin)
        server.fence = [
            MissionItem(i.seq, i.frame, i.command, 0, 0, i.param1, 0.0, 0.0, 0.0, i.x, i.y, 0.0, 1)
            for i in items
        ]
        server._clear()
        await wait_for(lambda: watch.state == "zones", 10.0)
        assert up.counters.no_mission_reported >= 1 and watch.counters.changes == 1
