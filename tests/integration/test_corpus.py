"""bench.corpus on real dask.distributed processes, loopback only, no fixed ports.

Two generated scenarios (``bench.scenarios --count 2 --seed 23``: 2 v 4 and 2 v 5) are flown
once on a LocalCluster through the Python API and once by the command line against a separately
started ``dask scheduler`` and two ``dask worker`` processes; the records must be identical
apart from the machine-dependent keys. Every socket either cluster listens on must be on
loopback. This tests the distribution, not the planner: the files get a ``planner:`` section
with a smaller optimiser budget (``BUDGET``), so that an engagement takes seconds, not 12 s, and
an unassigned enemy is moved 2.6 km abeam of UAV0, flying its course (``_threat_at_start``):
inside the 3 km threat radius at t = 0, a threat episode no plan avoids, which makes the 10x
recheck run (the planner flies these files clear of every threat radius otherwise).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import psutil
import pytest
import yaml
from distributed import Client

from bench.corpus import (
    VOLATILE_KEYS,
    CorpusReport,
    RunRecord,
    UsageError,
    discover,
    fly_one,
    loopback_address,
    main,
    run_corpus,
)
from bench.scenarios import write_corpus

# One worker runs the corpus that the tests here share, and runs them all.
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("corpus")]

ROOT = Path(__file__).resolve().parents[2]
DASK = Path(sys.executable).with_name("dask")
GENERATOR_SEED, COUNT = 23, 2
BUDGET = "planner:\n  population: 30\n  iterations: 30\n"
STARTUP_S = 60.0
CORPUS_TIMEOUT_S = 180.0
STOP_TIMEOUT_S = 10.0
BROKEN = "zz-broken.yaml"


@pytest.fixture(scope="module")
def corpus_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("corpus")
    for path in write_corpus(COUNT, GENERATOR_SEED, out):
        _threat_at_start(path)
        path.write_text(path.read_text(encoding="utf-8") + BUDGET, encoding="utf-8")
    return out


def _threat_at_start(path: Path, abeam_km: float = 2.6) -> None:
    doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    uav = doc["own"][0]
    heading = math.radians(90.0 - uav["heading_deg"])  # compass -> the paper's angle
    targets = {o.get("target") for o in doc["own"]}
    enemy = next(e for e in doc["enemies"] if e["id"] not in targets)
    enemy["x_km"] = round(uav["x_km"] - abeam_km * math.sin(heading), 3)
    enemy["y_km"] = round(uav["y_km"] + abeam_km * math.cos(heading), 3)
    enemy["heading_deg"] = uav["heading_deg"]
    path.write_text(yaml.safe_dump(doc, sort_keys=False), encoding="utf-8")


def listening_hosts(processes: list[psutil.Process]) -> set[str]:
    """The local addresses of every listening TCP socket of these processes."""
    hosts = set()
    for p in processes:
        for c in p.net_connections(kind="inet"):
            if c.status == psutil.CONN_LISTEN:
                hosts.add(c.laddr.ip)
    return hosts


@pytest.fixture(scope="module")
def local_run(corpus_dir: Path) -> tuple[CorpusReport, set[str]]:
    """The corpus on a 2-worker LocalCluster; while it runs, what its processes listen on."""
    hosts: set[str] = set()

    def progress(done: int, total: int, record: RunRecord) -> None:
        me = psutil.Process()
        hosts.update(listening_hosts([me, *me.children(recursive=True)]))

    return run_corpus(corpus_dir, 1, workers=2, progress=progress), hosts


def comparable(runs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: v for k, v in r.items() if k not in VOLATILE_KEYS} for r in runs]


def test_local_cluster_flies_every_file_and_seed(local_run):
    report, hosts = local_run
    assert [(r.file, r.seed) for r in report.runs] == [
        ("gen-s23-000.yaml", 1),
        ("gen-s23-001.yaml", 1),
    ]
    for r in report.runs:
        assert r.outcome in ("success", "lost", "timeout"), r.error
        assert r.n_own == 2 and r.lower_bound_s is not None
        assert (r.ratio is not None) == (r.outcome == "success")
        assert r.ratio is None or r.ratio >= 1.0  # never faster than the physical bound
        assert r.wall_s is not None and r.wall_s > 0
        assert all(c["constraint"] is not None for c in r.infeasible)
    threats = [e for r in report.runs for e in r.checked_episodes("threat")]
    assert threats, "at BUDGET these fly through threat radii: else the recheck goes untested"
    assert all(isinstance(e["recheck_feasible"], bool) for e in threats)
    assert all(isinstance(e["planner_knew"], bool) for e in threats)
    # Plain JSON: dumping and loading gives back the same values (no numpy, no tuples).
    data = report.to_json()
    assert json.loads(json.dumps(data)) == data
    assert hosts and all(h == "127.0.0.1" for h in hosts), hosts


def start(args: list[str], log: Path) -> subprocess.Popen[bytes]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    with log.open("wb") as out:
        return subprocess.Popen(args, cwd=ROOT, env=env, stdout=out, stderr=subprocess.STDOUT)


def stop(process: subprocess.Popen[bytes]) -> None:
    if process.poll() is None:
        process.terminate()
        try:
            process.wait(timeout=STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout=STOP_TIMEOUT_S)


def scheduler_address(scheduler_file: Path, process: subprocess.Popen[bytes]) -> str:
    deadline = time.monotonic() + STARTUP_S
    while time.monotonic() < deadline:
        assert process.poll() is None, "dask scheduler exited"
        if scheduler_file.exists():
            with_address = scheduler_file.read_text()
            if with_address.strip():
                return str(json.loads(with_address)["address"])
        time.sleep(0.2)
    raise AssertionError("dask scheduler wrote no scheduler file")


@pytest.fixture
def dask_cluster(tmp_path: Path) -> Iterator[tuple[str, list[subprocess.Popen[bytes]]]]:
    """A ``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1, free ports, no
    dashboard (and its HTTP routes, which listen even then, kept on loopback too)."""
    scheduler_file = tmp_path / "scheduler.json"
    loopback_http = ["--no-dashboard", "--dashboard-address", "127.0.0.1:0"]
    processes = [
        start(
            [str(DASK), "scheduler", "--host", "127.0.0.1", "--port", "0",
             "--scheduler-file", str(scheduler_file), *loopback_http],
            tmp_path / "scheduler.log",
        )
    ]  # fmt: skip
    try:
        address = scheduler_address(scheduler_file, processes[0])
        for i in range(2):
            processes.append(
                start(
                    [str(DASK), "worker", "--scheduler-file", str(scheduler_file),
                     "--host", "127.0.0.1", "--nthreads", "1", "--no-nanny",
                     "--death-timeout", "60", "--local-directory", str(tmp_path / f"w{i}"),
                     *loopback_http],
                    tmp_path / f"worker{i}.log",
                )
            )  # fmt: skip
        with Client(address, timeout=STARTUP_S) as client:
            client.wait_for_workers(2, timeout=STARTUP_S)
        yield address, processes
    finally:
        for process in reversed(processes):
            stop(process)


def test_scheduler_cli_gives_the_local_clusters_results(
    local_run, corpus_dir, dask_cluster, tmp_path
):
    """A broken file beside the two: named, skipped, the others flown, exit 1."""
    report, _ = local_run
    address, processes = dask_cluster
    assert address.startswith("tcp://127.0.0.1:")
    directory = tmp_path / "with-broken"
    shutil.copytree(corpus_dir, directory)
    (directory / BROKEN).write_text("name: broken\nspeed_mps: -5\n", encoding="utf-8")
    out = tmp_path / "out.json"
    cli = subprocess.run(
        [sys.executable, "-m", "bench.corpus", str(directory), "--scheduler", address,
         "--json", str(out)],
        cwd=ROOT, capture_output=True, text=True, timeout=CORPUS_TIMEOUT_S,
    )  # fmt: skip
    assert cli.returncode == 1, cli.stderr
    assert BROKEN in cli.stderr and BROKEN in cli.stdout
    assert cli.stdout.strip().splitlines()[-1] == "FAIL: 1 scenario file(s) did not load"
    data = json.loads(out.read_text())
    assert [b["file"] for b in data["summary"]["bad_files"]] == [BROKEN]
    local = comparable(report.to_json()["runs"])
    assert comparable(data["runs"]) == local
    assert "[1/2] gen-s23-00" in cli.stderr and "[2/2]" in cli.stderr  # progress lines
    assert listening_hosts([psutil.Process(p.pid) for p in processes]) == {"127.0.0.1"}


def test_a_non_loopback_scheduler_is_refused(corpus_dir):
    cli = subprocess.run(
        [sys.executable, "-m", "bench.corpus", str(corpus_dir), "--scheduler",
         "tcp://10.0.0.5:8786"],
        cwd=ROOT, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert cli.returncode == 2
    assert "10.0.0.5 is not a loopback address" in cli.stderr
    assert cli.stdout == ""


@pytest.mark.parametrize(
    "address", ["tcp://0.0.0.0:8786", "tcp://example.com:8786", "tcp://[::]:8786"]
)
def test_main_refuses_other_hosts_before_connecting(address, corpus_dir, capsys):
    assert main([str(corpus_dir), "--scheduler", address]) == 2
    assert "not a loopback address" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("address", "expected"),
    [
        ("tcp://127.0.0.1:8786", "tcp://127.0.0.1:8786"),
        ("127.1.2.3:8786", "tcp://127.1.2.3:8786"),
        ("tcp://localhost:8786", "tcp://localhost:8786"),
        ("tcp://[::1]:8786", "tcp://[::1]:8786"),
        ("tcp://[::ffff:127.0.0.1]:8786", "tcp://[::ffff:127.0.0.1]:8786"),
    ],
)
def test_loopback_addresses_are_accepted(address, expected):
    assert loopback_address(address) == expected


@pytest.mark.parametrize("address", ["tcp://192.168.1.1:8786", "tcp://localhost.evil:1",
                                     "udp://127.0.0.1:1", "tcp://:8786"])  # fmt: skip
def test_other_addresses_are_refused(address):
    with pytest.raises(UsageError):
        loopback_address(address)


def test_a_broken_file_is_named_and_the_others_kept(corpus_dir, tmp_path):
    shutil.copytree(corpus_dir, tmp_path / "c")
    (tmp_path / "c" / BROKEN).write_text("name: [unclosed\n", encoding="utf-8")
    corpus = discover(tmp_path / "c", seeds=2)
    assert [(Path(j.path).name, j.seed) for j in corpus.jobs] == [
        ("gen-s23-000.yaml", 1), ("gen-s23-000.yaml", 2),
        ("gen-s23-001.yaml", 1), ("gen-s23-001.yaml", 2),
    ]  # fmt: skip
    assert [b.file for b in corpus.bad_files] == [BROKEN]
    assert BROKEN in corpus.bad_files[0].error


def test_bad_directories_exit_2(tmp_path, capsys):
    for directory in (tmp_path / "missing", tmp_path):  # tmp_path has no yaml files
        assert main([str(directory)]) == 2
        assert str(directory) in capsys.readouterr().err


def test_a_run_that_raises_is_an_error_record(tmp_path):
    """What a worker returns when the run raises (here: the file vanished after the check)."""
    record = fly_one(str(tmp_path / "gone.yaml"), 1)
    assert record["outcome"] == "error"
    assert "gone.yaml" in record["error"]
    assert record["file"] == "gone.yaml" and record["seed"] == 1
