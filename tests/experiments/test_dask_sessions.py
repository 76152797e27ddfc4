"""Sessions as Dask tasks (holdsite.sessions): on a LocalCluster the command starts, on a cluster
of stock `dask scheduler` / `dask worker` processes, and through a worker killed mid-campaign.
Every process a test starts has its own ports and is stopped at its end; every wait is bounded."""

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("holdsite.sim")  # the harness runs the simulated cell
pytest.importorskip("distributed")

from holdsite.harness import config_text  # noqa: E402
from holdsite.sessions import SessionSpec, run_sessions  # noqa: E402

BIN = Path(sys.executable).parent
SHORT = "[session]\nmax_sim_seconds = 60.0\n"
KEYS = ("seed", "p1", "p2", "p3", "image_cycles", "attempts", "parts_removed", "parts_left", "sim_seconds")


def _specs(seeds, per_bin=2):
    return [SessionSpec(seed=s, parts={"connecting_rod": per_bin}, one_bin=True, config=config_text(SHORT),
                        name=f"seed_{s}") for s in seeds]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start(cmd):
    # Own session (process group): stopping it stops a worker's nanny and its worker process both.
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)


def _stop(p, sig=signal.SIGTERM):
    if p.poll() is None:
        try:
            os.killpg(p.pid, sig)
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=20)
        except ProcessLookupError:
            pass
    if p.stderr:
        p.stderr.close()


def _wait_workers(address, n, timeout=120):
    from distributed import Client

    with Client(address, timeout="30s") as c:
        c.wait_for_workers(n, timeout=timeout)


class _Cluster:
    """A stock `dask scheduler` on a port of its own and ``workers`` stock `dask worker`s."""

    def __init__(self, workers: int):
        self.port = _free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        self.procs = []
        self.scheduler = _start([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", str(self.port),
                                 "--dashboard-address", "127.0.0.1:0"])
        self.procs.append(self.scheduler)
        self.workers = [_start([str(BIN / "dask"), "worker", self.address, "--nthreads", "1", "--no-dashboard",
                                "--memory-limit", "0", "--host", "127.0.0.1"]) for _ in range(workers)]
        self.procs += self.workers

    def __enter__(self):
        try:
            _wait_workers(self.address, len(self.workers))
        except BaseException:
            self.__exit__()
            raise
        return self

    def __exit__(self, *exc):
        for p in reversed(self.procs):
            _stop(p)


def test_localcluster_of_two_workers_gives_the_in_process_results(tmp_path):
    seeds = [3000, 3001, 3002]
    here = run_sessions(_specs(seeds))
    got = []
    on_dask = run_sessions(_specs(seeds), jobs=2, out=tmp_path, progress=lambda spec, r: got.append(spec.seed))
    assert sorted(got) == seeds                                       # every session reported as it ended
    assert [{k: r[k] for k in KEYS} for r in on_dask] == [{k: r[k] for k in KEYS} for r in here]
    assert all(json.loads((tmp_path / f"seed_{s}.json").read_text())["seed"] == s for s in seeds)
    # Resumed from the saved files: nothing runs again.
    again = []
    assert run_sessions(_specs(seeds), jobs=2, out=tmp_path, progress=lambda spec, r: again.append(1)) == on_dask
    assert again == []


def test_a_session_that_raises_on_a_worker_is_a_record_not_a_crash():
    bad = SessionSpec(seed=1, parts={"no_such_part": 2}, one_bin=True, config=config_text(SHORT))
    (r,) = run_sessions([bad], jobs=1)
    assert r["finished"] is False and "no_such_part" in r["error"]


def test_campaign_on_a_stock_scheduler_and_worker(tmp_path):
    cfg = tmp_path / "short.toml"
    cfg.write_text(SHORT)
    args = ["campaign", "--parts", "connecting_rod", "--methods", "pj", "--arms", "designed", "--loads", "4", "--per-bin", "2",
            "--config", str(cfg), "--no-docs", "--json"]
    with _Cluster(workers=1) as cl:
        p = subprocess.run([str(BIN / "holdsite"), *args, "--scheduler", cl.address, "--out", str(tmp_path / "remote")],
                           capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    local = subprocess.run([str(BIN / "holdsite"), *args, "--jobs", "1", "--out", str(tmp_path / "local")],
                           capture_output=True, text=True, timeout=600)
    assert local.returncode == 0, local.stderr
    strip = lambda rows: [{k: v for k, v in r.items() if k != "wall_seconds"} for r in rows]  # noqa: E731
    assert strip(json.loads(p.stdout)) == strip(json.loads(local.stdout))
    assert sorted(f.name for f in (tmp_path / "remote" / "connecting_rod" / "designed").iterdir()) == [
        "seed_1000.json", "seed_1001.json"]


def test_no_scheduler_there_is_a_clear_error_in_bounded_time(tmp_path):
    # The wait to connect is Dask's own setting (30 s unless set): here the user's 3 s.
    wait = "3s"
    env = {**os.environ, "DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": wait}
    t0 = time.monotonic()
    p = subprocess.run([str(BIN / "holdsite"), "campaign", "--parts", "connecting_rod", "--methods", "pj", "--arms", "designed", "--loads", "2",
                        "--scheduler", f"tcp://127.0.0.1:{_free_port()}", "--out", str(tmp_path), "--no-docs"],
                       capture_output=True, text=True, timeout=120, env=env)
    took = time.monotonic() - t0
    assert p.returncode == 2 and "--scheduler tcp://127.0.0.1:" in p.stderr and "dask scheduler" in p.stderr, p.stderr
    assert f"in {wait}" in p.stderr, p.stderr
    assert took < 20, took


@pytest.mark.parametrize("wait,where", [("banana", "scheduler"), ("-5s", "scheduler"), ("0s", "local"), ("banana", "local")])
def test_a_wait_that_is_no_duration_is_refused_at_once(tmp_path, wait, where):
    env = {**os.environ, "DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": wait}
    cluster = ["--scheduler", f"tcp://127.0.0.1:{_free_port()}"] if where == "scheduler" else ["--jobs", "1"]
    p = subprocess.run([str(BIN / "holdsite"), "campaign", "--parts", "connecting_rod", "--methods", "pj", "--arms", "designed", "--loads", "2",
                        *cluster, "--out", str(tmp_path), "--no-docs"],
                       capture_output=True, text=True, timeout=60, env=env)
    assert p.returncode == 2 and "DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT" in p.stderr and "Traceback" not in p.stderr, p.stderr


def test_a_worker_killed_mid_campaign_its_sessions_run_elsewhere(tmp_path):
    from distributed import Client

    cfg = tmp_path / "short.toml"
    cfg.write_text("[session]\nmax_sim_seconds = 120.0\n")
    out = tmp_path / "camp"
    seeds = [1000, 1001, 1002, 1003]
    args = ["campaign", "--parts", "connecting_rod", "--methods", "pj", "--arms", "designed", "--seeds", ",".join(map(str, seeds)),
            "--per-bin", "4", "--config", str(cfg), "--no-docs", "--json", "--out", str(out)]
    with _Cluster(workers=2) as cl, Client(cl.address, timeout="30s") as client:
        pids = client.run(os.getpid)                       # worker address -> its process
        camp = subprocess.Popen([str(BIN / "holdsite"), *args, "--scheduler", cl.address],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            victim, deadline = None, time.monotonic() + 300
            while victim is None and time.monotonic() < deadline and camp.poll() is None:
                busy = [w for w, tasks in client.processing().items() if tasks]
                victim = busy[0] if busy else None
                time.sleep(0.2)
            assert victim is not None, "no worker ever had a session"
            lost = set(client.processing()[victim])
            os.killpg(os.getpgid(pids[victim]), signal.SIGKILL)    # the worker and its nanny: no restart
            stdout, stderr = camp.communicate(timeout=600)
        finally:
            if camp.poll() is None:
                camp.kill()
                camp.communicate()
        survivors = set(client.run(os.getpid))
    assert camp.returncode == 0, stderr
    assert lost and victim not in survivors
    (row,) = json.loads(stdout)
    assert row["sessions"] == len(seeds) and row["parts_loaded"] == 2 * 4 * len(seeds)
    assert sorted(f.name for f in (out / "connecting_rod" / "designed").iterdir()) == [f"seed_{s}.json" for s in seeds]
