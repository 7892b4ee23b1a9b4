"""The SITL run: the world and referee on a paced clock, the MAVLink vehicles on UDP links.

Every tick (0.1 s of sim time) is: ``world.step`` then ``referee.judge`` (exactly as the offline
runner drives them), then the truth log, then the streams. Ticks are paced by absolute wall-clock
deadlines ``start + k * TICK_S / speed``, so the sim never drifts; if the machine falls behind, the
late ticks run back to back until the schedule is caught up.
"""

from __future__ import annotations

import asyncio
import logging
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from sim.dropout import Dropout, GatedTransmit, silenced
from sim.enemies import EnemyFeed, EnemyReporter
from sim.kill import Kill, killed
from sim.link import Faults, LinkSet, OutAddress, Route, UdpLink
from sim.mission_server import MissionResult
from sim.profiles import Profile
from sim.referee import Referee
from sim.truth import TruthLog
from sim.vehicle import ModeChange, Vehicle
from sim.world import TICK_S, Event, World
from swarm_common.mavlink import Message
from swarm_common.scenario import Scenario
from swarm_common.signing import Signing
from swarm_common.zones import Airspace

log = logging.getLogger(__name__)

PROTOCOL_POLL_S = 0.02
"""Wall-clock period of the mission-protocol timers (retries are 250 ms and up)."""
BEHIND_WARN_S = 2.0
"""Wall seconds behind its schedule at which the sim says it cannot keep its ``--speed``."""


@dataclass(frozen=True)
class SimConfig:
    scenario: Scenario
    outs: tuple[OutAddress, ...]
    profile: Profile
    speed: float = 1.0
    enemy_feed: EnemyFeed = EnemyFeed.BOTH
    truth_path: Path | None = None
    seed: int = 0
    duration_s: float | None = None
    faults: Faults = field(default_factory=Faults)
    signing: Signing | None = None  # sign everything sent, refuse unsigned/forged/replayed input
    dropouts: tuple[Dropout, ...] = ()
    kills: tuple[Kill, ...] = ()  # shot down at T: stops flying and reporting for good


@dataclass(frozen=True)
class LinkInfo:
    out: str
    local: str
    local_port: int


class Sim:
    def __init__(self, config: SimConfig) -> None:
        self.config = config
        s = config.scenario
        self.world = World(s, config.seed)
        # The referee judges each UAV against the scenario's no-fly zones and the fence its
        # vehicle holds now (asked every tick: a fence may be loaded at any time).
        self.referee = Referee(self.world, airspaces=self._airspaces_of)
        self.links = LinkSet(
            [
                UdpLink(i, out, config.faults, config.seed, self._on_message, config.signing)
                for i, out in enumerate(config.outs)
            ]
        )
        self.truth = TruthLog(config.truth_path) if config.truth_path is not None else None
        epoch = time.time()
        self.vehicles = [
            Vehicle(
                uav,
                spec,
                s,
                config.profile,
                self._radio(spec.sysid),
                time.monotonic,
                epoch,
                self._on_mission_result,
                config.signing,
                on_mode_change=self._on_mode_change,
                on_fence_change=self._on_fence_change,
            )
            for uav, spec in zip(self.world.own, s.own, strict=True)
        ]
        self._by_sysid = {v.sysid: v for v in self.vehicles}
        self._by_id = {v.uav.id: v for v in self.vehicles}
        self.enemies = EnemyReporter(
            self.world.enemies, s, config.enemy_feed, self.links, config.signing
        )
        self.tick = 0
        self.behind_warned = False

    def _radio(self, sysid: int) -> GatedTransmit:
        """A vehicle's transmitter, silent while one of its dropouts lasts, and once killed."""
        return GatedTransmit(self.links, lambda: not self.silent(sysid))

    def silent(self, sysid: int) -> bool:
        t = self.world.t
        return silenced(self.config.dropouts, sysid, t) or killed(self.config.kills, sysid, t)

    async def start(self) -> list[LinkInfo]:
        infos = []
        for link in self.links.links:
            host, port = await link.open()
            infos.append(LinkInfo(str(link.out), f"udp:{host}:{port}", port))
        if self.truth is not None:
            self.truth.scenario(self.config.scenario)
            self.truth.state(self.world.t, self.world.aircraft)
        return infos

    async def run(self, stop: asyncio.Event) -> None:
        """Tick until ``stop`` is set or ``duration_s`` of sim time have passed."""
        poller = asyncio.create_task(self._poll_protocol(stop))
        try:
            await self._pace(stop)
        finally:
            poller.cancel()
            await asyncio.gather(poller, return_exceptions=True)

    async def _pace(self, stop: asyncio.Event) -> None:
        loop = asyncio.get_running_loop()
        period = TICK_S / self.config.speed
        start = loop.time()
        duration = self.config.duration_s
        while not stop.is_set():
            if duration is not None and self.world.t + 1e-9 >= duration:
                return
            deadline = start + (self.tick + 1) * period
            behind = loop.time() - deadline
            if behind > BEHIND_WARN_S and not self.behind_warned:
                self.behind_warned = True  # once: the run goes on, slower than asked
                log.warning("the sim cannot keep --speed %g: %.1f s behind real time",
                            self.config.speed, behind)  # fmt: skip
            await asyncio.sleep(max(0.0, deadline - loop.time()))
            if stop.is_set():
                return
            self.step()

    async def _poll_protocol(self, stop: asyncio.Event) -> None:
        while not stop.is_set():
            for v in self.vehicles:
                v.missions.poll()
            await asyncio.sleep(PROTOCOL_POLL_S)

    def step(self) -> None:
        """One tick: step, judge, log the truth, send the streams."""
        self.tick += 1
        events = self.world.step(TICK_S)
        for v in self.vehicles:
            if v.alive and killed(self.config.kills, v.sysid, self.world.t):
                events += self.referee.kill(v.uav.id)
        events += self.referee.judge()
        for e in events:
            self._on_event(e)
        t = self.world.t
        if self.truth is not None:
            self.truth.state(t, self.world.aircraft)
        for v in self.vehicles:
            v.on_tick(self.tick, t)
        self.enemies.on_tick(self.tick, t)

    def _on_event(self, e: Event) -> None:
        if e.kind == "reached":
            seq = e.detail["seq"]
            assert isinstance(seq, int)
            self._by_id[e.id].on_reached(seq)
            return
        if e.kind == "lost":
            self._by_id[e.id].shoot_down()  # a kill's vehicle is down already: idempotent
        log.info("t=%.1f %s %s %s", e.t, e.kind, e.id, e.detail)
        if self.truth is not None:
            self.truth.event(e.t, e.kind, e.id or None, **e.detail)

    def _airspaces_of(self, uav_id: str) -> tuple[Airspace, ...]:
        no_fly = self.config.scenario.no_fly
        vehicle = getattr(self, "_by_id", {}).get(uav_id)  # none yet while the referee starts
        fence = () if vehicle is None else vehicle.fence_held
        return ((no_fly,) if no_fly else ()) + fence

    def _on_fence_change(self, uav_id: str, airspaces: tuple[Airspace, ...]) -> None:
        """A vehicle's geofence changed: into the truth log, as the airspaces it holds the UAV
        to (its autopilot's inclusion rule applied), so that flown tracks can be judged."""
        zones = sum(len(a.zones) for a in airspaces)
        log.info("t=%.1f fence %s: %d zones in %d airspaces", self.world.t, uav_id, zones,
                 len(airspaces))  # fmt: skip
        if self.truth is not None:
            self.truth.event(
                self.world.t, "fence", uav_id, airspaces=[asdict(a) for a in airspaces]
            )

    def _on_mission_result(self, uav_id: str, r: MissionResult) -> None:
        kind = "mission_accepted" if r.accepted else "mission_rejected"
        log.info(
            "t=%.1f %s %s: %d items from %d/%d (%s)",
            self.world.t,
            kind,
            uav_id,
            r.count,
            r.partner_sysid,
            r.partner_compid,
            r.result,
        )
        items = [self._by_id[uav_id].item_km(it) for it in r.items]
        if r.accepted:
            self.referee.judge_mission(uav_id, items)
        if self.truth is not None:
            self.truth.event(
                self.world.t,
                kind,
                uav_id,
                count=r.count,
                result=r.result,
                partner_sysid=r.partner_sysid,
                partner_compid=r.partner_compid,
                items=[[round(x, 6), round(y, 6)] for x, y in items],
            )

    def _on_mode_change(self, uav_id: str, m: ModeChange) -> None:
        log.info("t=%.1f mode %s %s by %d/%d", self.world.t, uav_id, m.name, m.by_sysid,
                 m.by_compid)  # fmt: skip
        if self.truth is not None:
            self.truth.mode(self.world.t, uav_id, m.name, m.mission, m.by_sysid, m.by_compid)

    def _on_message(self, msg: Message, route: Route) -> None:
        target = getattr(msg, "target_system", None)
        if target is None:
            return  # HEARTBEATs and streams of the clients: nothing to answer
        if target == 0:
            for v in self.vehicles:
                if not self.silent(v.sysid):
                    v.handle(msg, route)
        else:
            vehicle = self._by_sysid.get(int(target))
            if vehicle is not None and not self.silent(vehicle.sysid):
                vehicle.handle(msg, route)

    def malformed_datagrams(self) -> int:
        return sum(link.stats.malformed for link in self.links.links)

    def signature_rejected(self) -> int:
        return sum(link.stats.signature_rejected for link in self.links.links)

    def close(self) -> None:
        """Close the sockets and the truth log; call it before the event loop ends."""
        self.links.close()
        if self.truth is not None:
            self.truth.close()
            self.truth = None
