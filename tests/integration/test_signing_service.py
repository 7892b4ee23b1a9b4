"""MAVLink 2 signing on the service side: spoofed reports do not move tracks; key file checks.

The daemon (``Service``) runs in-process on a free loopback port with ``signing.require``; the
test plays the vehicles, signing with the shared key, and rogues that send unsigned, wrongly
signed or replayed position reports for ids the service knows.
"""

from __future__ import annotations

import asyncio
import os
import shutil
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from dataclasses import replace
from pathlib import Path

import pytest

from planner_service.cli import main as planner_main
from planner_service.config import load_config
from planner_service.demo import config_for, free_udp_port
from planner_service.service import Service
from planner_service.status_view import status_text
from sim.cli import main as sim_main
from swarm_common.mavlink import MAV_COMP_ID_ADSB, Encoder
from swarm_common.scenario import load_scenario
from swarm_common.signing import KeyFileError, Signing, load_key, parse_key, write_key
from tests.integration.mavcraft import Sender, adsb, gpi

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "config" / "scenario-paper.yaml"
KEY = bytes(range(32))


@asynccontextmanager
async def signed_service(work: Path, require: bool = True) -> AsyncIterator[tuple[Service, int]]:
    port = free_udp_port()
    config = config_for(
        load_scenario(PAPER), port, work / "control.sock", speed=1.0, profile="px4", seed=1
    )
    service = Service(replace(config, signing=Signing(KEY, require=require)), control=False)
    await service.start()
    try:
        yield service, port
    finally:
        await service.stop()


async def settle() -> None:
    await asyncio.sleep(0.15)


async def test_spoofed_reports_do_not_move_tracks(short_dir: Path) -> None:
    async with signed_service(short_dir) as (service, port):
        origin = service.config.origin
        icao = service.config.enemies[0].icao
        assert icao is not None
        vehicle, relay = Encoder(1, 1, Signing(KEY)), Encoder(1, MAV_COMP_ID_ADSB, Signing(KEY))
        honest, rogue = Sender(port), Sender(port)
        try:
            first = honest.send_msg(vehicle, gpi(origin, 1.0, 2.0))
            honest.send_msg(relay, adsb(origin, icao, 5.0, 6.0))
            await settle()
            own, enemy = service.tracks.own["UAV0"], service.tracks.enemies["ENEMY0"]
            assert (round(own.x_km, 3), round(own.y_km, 3)) == (1.0, 2.0)
            assert (round(enemy.x_km, 3), round(enemy.y_km, 3)) == (5.0, 6.0)

            # Unsigned, as PX4 would accept ADSB_VEHICLE; then signed with the wrong key.
            for enc in (Encoder(1, 1), Encoder(1, 1, Signing(bytes(32)))):
                rogue.send_msg(enc, gpi(origin, -30.0, -30.0))
            for enc in (Encoder(1, MAV_COMP_ID_ADSB), Encoder(200, 1, Signing(bytes(32)))):
                rogue.send_msg(enc, adsb(origin, icao, -30.0, -30.0))
            rogue.send(first)  # a replay of the vehicle's own signed report
            await settle()
            assert service.tracks.own["UAV0"] is own  # not even re-stamped
            assert service.tracks.enemies["ENEMY0"] is enemy

            # The honest vehicle is still heard after all that.
            honest.send_msg(vehicle, gpi(origin, 1.5, 2.5))
            await settle()
            assert round(service.tracks.own["UAV0"].x_km, 3) == 1.5
        finally:
            honest.close()
            rogue.close()

        status = service.status()
        sig = status["links"][0]["signing"]
        assert sig["unsigned_rejected"] == 2
        assert sig["bad_signature"] == 2
        assert sig["replayed"] == 1
        assert sig["signed_ok"] >= 3
        assert status["links"][0]["signature_rejected"] == 5
        assert status["links"][0]["malformed"] == 0
        text = status_text(status)
        assert "signing: required" in text
        assert "2 bad signature, 1 replayed" in text


async def test_require_false_accepts_unsigned_but_never_bad(short_dir: Path) -> None:
    async with signed_service(short_dir, require=False) as (service, port):
        origin = service.config.origin
        s = Sender(port)
        try:
            s.send_msg(Encoder(1, 1), gpi(origin, 1.0, 1.0))
            s.send_msg(Encoder(2, 1, Signing(bytes(32))), gpi(origin, 1.0, 1.0))
            await settle()
        finally:
            s.close()
        assert "UAV0" in service.tracks.own
        assert "UAV1" not in service.tracks.own
        sig = service.status()["links"][0]["signing"]
        assert (sig["unsigned_accepted"], sig["bad_signature"]) == (1, 1)


# --- the key file --------------------------------------------------------------------------


def test_key_formats(tmp_path: Path) -> None:
    assert parse_key(KEY.hex().encode() + b"\n") == KEY
    assert parse_key(KEY) == KEY
    assert parse_key(KEY + bytes(8)) == KEY  # PX4's mavlink-signing-key.bin
    with pytest.raises(KeyFileError, match="64 hex digits"):
        parse_key(b"short")
    path = tmp_path / "key"
    key = write_key(path)
    assert os.stat(path).st_mode & 0o777 == 0o600
    assert load_key(path) == key
    with pytest.raises(FileExistsError):
        write_key(path)  # never overwrites a key


@pytest.mark.parametrize("mode", [0o640, 0o604, 0o644, 0o660])
def test_key_readable_by_others_is_refused(tmp_path: Path, mode: int) -> None:
    path = tmp_path / "key"
    path.write_text(KEY.hex())
    path.chmod(mode)
    with pytest.raises(KeyFileError, match="chmod 600"):
        load_key(path)


def test_open_key_file_exits_2_in_both_programs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    key = tmp_path / "signing.key"
    key.write_text(KEY.hex())
    key.chmod(0o644)
    shutil.copy(PAPER, tmp_path / "scenario-paper.yaml")
    text = (ROOT / "config" / "planner.yaml").read_text()
    cfg = tmp_path / "planner.yaml"
    cfg.write_text(text + "\nsigning: {key_file: signing.key, require: true}\n")

    assert planner_main(["run", "--config", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert "signing.key_file" in err and "chmod 600" in err

    port = free_udp_port()
    argv = ["--scenario", str(PAPER), "--out", f"udp:127.0.0.1:{port}", "--signing-key", str(key)]
    assert sim_main(argv) == 2
    assert "chmod 600" in capsys.readouterr().err

    key.chmod(0o600)
    config = load_config(cfg)
    assert config.signing is not None and config.signing.key == KEY
    assert config.signing.require
    assert "key" not in repr(config.signing).replace("key_", "")  # the key never in a repr
