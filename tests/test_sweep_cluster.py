"""Sweeps on a real Dask scheduler and worker processes: the FMUs shipped as bytes, rows
streamed to a dataset and resumed after an interrupt, a worker killed mid-sweep.

The scheduler and two workers run as ``python -m dask scheduler|worker`` processes on
127.0.0.1 (random ports), each worker in its own folder under tmp_path and with only
lanekeep's sources on its path; no worker is told where the client's FMUs are.
Every process started here is stopped in a finally, with timeouts.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pandas as pd
import pytest

#: real scheduler and worker processes, each run through the FMUs: the slow suite
pytestmark = pytest.mark.slow

from lanekeep.errors import ManifestError
from lanekeep.study import sweep_worker
from lanekeep.study.sweep import plan, plan_info, run_sweep
from lanekeep.study.sweep_store import MANIFEST, Dataset, read_rows

SRC = Path(__file__).resolve().parents[1] / "src"
#: A short run keeps the tests quick: 2 s of driving is 50 communication steps.
STOP = 2.0
#: Generous limits for process start-up and shut-down on a loaded 2-core machine
#: (a scheduler starts in ~2 s, a worker in ~3 s when idle).
START_TIMEOUT, STOP_TIMEOUT = 90.0, 30.0


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(SRC)               # lanekeep's sources, nothing of the tests
    env.pop("DASK_SCHEDULER_ADDRESS", None)
    return env


class Processes:
    """Child processes, each in a session of its own (so a nanny and its worker go
    together), stopped by SIGTERM, then SIGKILL of the group after a timeout."""

    def __init__(self) -> None:
        self.procs: list[subprocess.Popen] = []

    def start(self, args: list[str], cwd: Path, log: Path) -> subprocess.Popen:
        with open(log, "wb") as fh:
            p = subprocess.Popen(args, cwd=cwd, env=_env(), stdout=fh,
                                 stderr=subprocess.STDOUT, start_new_session=True)
        self.procs.append(p)
        return p

    @staticmethod
    def _group_alive(pgid: int) -> bool:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            return True
        return True

    def stop(self, p: subprocess.Popen) -> None:
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
            try:
                p.wait(STOP_TIMEOUT)
            except subprocess.TimeoutExpired:
                pass
        deadline = time.monotonic() + STOP_TIMEOUT
        while self._group_alive(p.pid) and time.monotonic() < deadline:
            time.sleep(0.1)                    # the nanny's worker closing
        if self._group_alive(p.pid):
            os.killpg(p.pid, signal.SIGKILL)
        try:
            p.wait(STOP_TIMEOUT)
        except subprocess.TimeoutExpired:
            pass

    def stop_all(self) -> None:
        for p in reversed(self.procs):
            self.stop(p)
        left = [p.pid for p in self.procs if self._group_alive(p.pid)]
        assert not left, f"process groups left running: {left}"


def _python_m(*args: str) -> list[str]:
    return [sys.executable, "-m", *args]


def _start_scheduler(procs: Processes, root: Path) -> str:
    """A scheduler process on loopback (its files in ``root``); its address."""
    sched_file = root / "scheduler.json"
    procs.start(_python_m("dask", "scheduler", "--host", "127.0.0.1", "--port", "0",
                          "--no-dashboard", "--scheduler-file", str(sched_file)),
                root, root / "scheduler.log")
    deadline = time.monotonic() + START_TIMEOUT
    while not sched_file.exists() or not sched_file.read_text().strip():
        assert time.monotonic() < deadline, (root / "scheduler.log").read_text()
        time.sleep(0.1)
    time.sleep(0.2)                            # the file is written in one go; be safe
    return json.loads(sched_file.read_text())["address"]


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """``{"address", "folders"}``: a scheduler and two single-threaded workers."""
    root = tmp_path_factory.mktemp("cluster")
    procs = Processes()
    try:
        address = _start_scheduler(procs, root)
        folders = []
        for i in (1, 2):
            w = root / f"worker{i}"
            w.mkdir()
            folders.append(w)
            procs.start(_python_m("dask", "worker", address, "--nworkers", "1", "--nthreads",
                                  "1", "--no-dashboard", "--host", "127.0.0.1",
                                  "--local-directory", str(w), "--name", f"w{i}",
                                  "--death-timeout", "30"), w, w / "worker.log")
        from distributed import Client
        with Client(address, timeout=START_TIMEOUT) as c:
            c.wait_for_workers(2, timeout=START_TIMEOUT)
        yield {"address": address, "folders": folders}
    finally:
        procs.stop_all()


@pytest.fixture
def fmu_copy(fmus, tmp_path):
    """The session's FMUs copied into a folder of this test's (the client's folder)."""
    d = tmp_path / "client_fmus"
    d.mkdir()
    return {k: Path(shutil.copy(v, d / Path(v).name)) for k, v in fmus.items()}


def _rows(df: pd.DataFrame) -> pd.DataFrame:
    return df.drop(columns=["worker_pid"])


def _specs(samples: int, seed: int, stop: float = STOP):
    return plan("paper", samples, "all", seed, ["pd", "preview"], stop_time=stop)


def _info(samples: int, seed: int, stop: float = STOP) -> dict:
    return plan_info("paper", samples, "all", seed, ["pd", "preview"], stop_time=stop)


def test_real_scheduler_gives_the_local_cluster_rows(cluster, fmu_copy, tmp_path,
                                                     monkeypatch):
    specs = _specs(4, seed=21)
    local = run_sweep(specs, fmu_copy["controller"], fmu_copy["plant"], workers=2,
                      progress=False, out=tmp_path / "local.parquet")
    # the client reads the archives once, then its folder goes: no worker can use it
    read = sweep_worker.bundle_from_files

    def read_then_delete(c, p):
        bundle = read(c, p)
        shutil.rmtree(Path(c).parent)
        return bundle

    monkeypatch.setattr(sweep_worker, "bundle_from_files", read_then_delete)
    remote = run_sweep(specs, fmu_copy["controller"], fmu_copy["plant"],
                       scheduler=cluster["address"], progress=False,
                       out=tmp_path / "remote.parquet", part_rows=3)
    assert not fmu_copy["controller"].exists()
    assert list(remote["run_id"]) == [s.run_id for s in specs]
    assert _rows(remote).equals(_rows(local))
    assert remote["completed"].all()
    assert remote["worker_pid"].nunique() == 2          # both workers ran some

    from distributed import Client

    def fmu_folders(dask_worker):                   # runs on each worker
        return [p.folder for n, p in dask_worker.plugins.items()
                if n.startswith("lanekeep-fmus-")]

    with Client(cluster["address"], timeout=START_TIMEOUT) as c:
        got = c.run(fmu_folders)
    homes = [str(f) for f in cluster["folders"]]
    for folders in got.values():                     # each worker its own copy, at home
        assert folders and all(any(f.startswith(h + os.sep) for h in homes) for f in folders)
    assert len({f for fs in got.values() for f in fs}) == len(got)


def _cli(*args: str) -> list[str]:
    return _python_m("lanekeep.cli", "sweep", *args)


def test_interrupted_sweep_resumes_to_the_same_rows(cluster, fmu_copy, tmp_path):
    samples, seed, stop = 24, 8, 4.0                 # 48 runs of 4 s: a few s on 2 workers
    specs = _specs(samples, seed, stop)
    reference = run_sweep(specs, fmu_copy["controller"], fmu_copy["plant"],
                          scheduler=cluster["address"], progress=False,
                          out=tmp_path / "reference.parquet")
    out = tmp_path / "sweep.parquet"
    args = ["--samples", str(samples), "--seed", str(seed), "--controllers", "pd,preview",
            "--stop-time", str(stop), "--scheduler", cluster["address"],
            "--fmus", str(fmu_copy["controller"].parent)]
    procs = Processes()
    try:
        client = procs.start(_cli(*args, "--out", str(out), "--part-rows", "2", "--quiet"),
                             tmp_path, tmp_path / "client.log")
        deadline = time.monotonic() + START_TIMEOUT
        while not list(out.glob("part-*.parquet")):
            assert client.poll() is None, (tmp_path / "client.log").read_text()
            assert time.monotonic() < deadline, "no part written"
            time.sleep(0.02)
        client.send_signal(signal.SIGINT)
        rc = client.wait(STOP_TIMEOUT)
    finally:
        procs.stop_all()
    log = (tmp_path / "client.log").read_text()
    assert rc == 130, log
    assert "--resume" in log
    parts = list(out.glob("part-*.parquet"))
    ids = pd.concat([pd.read_parquet(p, columns=["run_id"]) for p in parts])["run_id"]
    assert ids.is_unique                             # each finished run written once
    before = len(ids)
    assert 0 < before < len(specs), log              # interrupted part-way, rows kept
    assert (out / MANIFEST).is_file()

    # the first command again would discard the rows: refused, pointing at --resume
    res = subprocess.run(_cli(*args, "--out", str(out), "--quiet"), cwd=tmp_path, env=_env(),
                         check=False, capture_output=True, text=True, timeout=START_TIMEOUT)
    assert res.returncode == 2 and "unfinished sweep" in res.stderr, res.stderr
    assert len(Dataset(out).done_ids()) == before

    # resume: only the missing run ids run; the union is the uninterrupted sweep
    res = subprocess.run(_cli("--resume", str(out), "--scheduler", cluster["address"],
                              "--fmus", str(fmu_copy["controller"].parent)),
                         cwd=tmp_path, env=_env(), check=False, capture_output=True, text=True,
                         timeout=START_TIMEOUT + 120)
    assert res.returncode == 0, res.stderr
    assert f"{len(specs)}/{len(specs)} runs done ({len(specs) - before} in this session)" \
        in res.stderr
    got = read_rows(out)
    assert list(got["run_id"]) == list(range(len(specs)))
    assert _rows(got).equals(_rows(reference))


def test_resume_refuses_another_sweep(cluster, fmu_copy, tmp_path):
    out = tmp_path / "sweep.parquet"
    specs = _specs(1, seed=3)
    run_sweep(specs, fmu_copy["controller"], fmu_copy["plant"], scheduler=cluster["address"],
              progress=False, out=out, plan_info=_info(1, seed=3))
    with pytest.raises(ManifestError, match=r"plan\.seed: 3 there, 4 here; .*specs_sha256"):
        run_sweep(_specs(1, seed=4), fmu_copy["controller"], fmu_copy["plant"],
                  scheduler=cluster["address"], progress=False, out=out, resume=True,
                  plan_info=_info(1, seed=4))
    # the CLI names the option that differs
    res = subprocess.run(_cli("--resume", str(out), "--seed", "4", "--fmus",
                              str(fmu_copy["controller"].parent)),
                         cwd=tmp_path, env=_env(), check=False, capture_output=True, text=True,
                         timeout=START_TIMEOUT)
    assert res.returncode == 2
    assert "holds another sweep; differences: plan.seed: 3 there, 4 here;" in res.stderr
    # other FMUs: the digests differ
    other = tmp_path / "other"
    other.mkdir()
    shutil.copy(fmu_copy["controller"], other / "BicyclePlant.fmu")
    shutil.copy(fmu_copy["plant"], other / "LaneKeepingController.fmu")
    with pytest.raises(ManifestError, match=r"fmus\.controller: [0-9a-f]{12}\.\.\. there"):
        run_sweep(specs, other / "LaneKeepingController.fmu", other / "BicyclePlant.fmu",
                  progress=False, out=out, resume=True, plan_info=_info(1, seed=3))
    assert len(Dataset(out).done_ids()) == len(specs)     # the refusals wrote nothing


def test_killed_worker_on_the_real_scheduler_loses_no_row(cluster, fmu_copy, tmp_path):
    from distributed import Client

    specs = _specs(24, seed=5, stop=4.0)
    reference = run_sweep(specs, fmu_copy["controller"], fmu_copy["plant"], workers=1,
                          progress=False)
    out = tmp_path / "sweep.parquet"
    with Client(cluster["address"], timeout=START_TIMEOUT) as client:
        victim = next(iter(client.run(os.getpid).values()))
        killed = {}

        def killer():                                # after the first rows are on disk
            deadline = time.monotonic() + START_TIMEOUT
            while not list(out.glob("part-*.parquet")) and time.monotonic() < deadline:
                time.sleep(0.02)
            os.kill(victim, signal.SIGKILL)
            killed["at"] = time.monotonic()

        t = threading.Thread(target=killer)
        t.start()
        try:
            got = run_sweep(specs, fmu_copy["controller"], fmu_copy["plant"], client=client,
                            progress=False, out=out, part_rows=2)
            end = time.monotonic()
        finally:
            t.join(START_TIMEOUT)
        client.wait_for_workers(2, timeout=START_TIMEOUT)     # the nanny restarted it
        after = set(client.run(os.getpid).values())
    assert killed["at"] < end                        # the worker died while the sweep ran
    assert victim not in after
    assert list(got["run_id"]) == list(range(len(specs)))     # every row, once
    assert _rows(got).equals(_rows(reference))


def _scheduler_and_worker(procs: Processes, root: Path) -> str:
    """A scheduler of its own (to be killed) and one worker; its address."""
    address = _start_scheduler(procs, root)
    w = root / "worker"
    w.mkdir()
    procs.start(_python_m("dask", "worker", address, "--nworkers", "1", "--nthreads", "1",
                          "--no-dashboard", "--host", "127.0.0.1", "--local-directory", str(w),
                          "--death-timeout", "10"), w, w / "worker.log")
    return address


def test_a_scheduler_killed_mid_sweep_ends_in_one_line_and_resumes(cluster, fmu_copy,
                                                                   tmp_path):
    """SIGKILL of the scheduler while the client sweeps: the client ends (once it stops
    trying to reconnect) with one line naming what is on disk and the resume command, exit
    75, no traceback (it printed distributed.client.ClosedClientError's traceback); the
    resume against another scheduler gives every row, equal to an uninterrupted sweep."""
    samples, seed, stop = 40, 9, 4.0                 # 80 runs: tens of s on one worker
    specs = _specs(samples, seed, stop)
    out = tmp_path / "sweep.parquet"
    fmus = str(fmu_copy["controller"].parent)
    env = dict(_env(), DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT="5s")
    procs = Processes()
    try:
        address = _scheduler_and_worker(procs, tmp_path)
        with open(tmp_path / "client.log", "wb") as fh:
            client = subprocess.Popen(
                _cli("--samples", str(samples), "--seed", str(seed), "--controllers",
                     "pd,preview", "--stop-time", str(stop), "--scheduler", address,
                     "--fmus", fmus, "--out", str(out), "--part-rows", "2", "--quiet"),
                cwd=tmp_path, env=env, stdout=fh, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + START_TIMEOUT
        while not list(out.glob("part-*.parquet")):
            assert client.poll() is None, (tmp_path / "client.log").read_text()
            assert time.monotonic() < deadline, "no part written"
            time.sleep(0.05)
        os.killpg(procs.procs[0].pid, signal.SIGKILL)            # the scheduler
        rc = client.wait(START_TIMEOUT + 60)
    finally:
        procs.stop_all()
    log = (tmp_path / "client.log").read_text()
    lines = [x for x in log.splitlines() if x.strip()]
    assert rc == 75, log
    assert "Traceback" not in log and len(lines) == 1, log
    assert lines[0].startswith("lanekeep: the Dask scheduler") and "is gone" in lines[0], log
    assert f"`lanekeep sweep --resume {out} --scheduler ADDRESS`" in lines[0], log
    before = len(Dataset(out).done_ids())
    assert 0 < before < len(specs) and f"{before} of {len(specs)} runs are in" in lines[0]

    res = subprocess.run(_cli("--resume", str(out), "--scheduler", cluster["address"],
                              "--fmus", fmus, "--quiet"),
                         cwd=tmp_path, env=_env(), check=False, capture_output=True, text=True,
                         timeout=START_TIMEOUT + 180)
    assert res.returncode == 0, res.stderr
    reference = run_sweep(specs, fmu_copy["controller"], fmu_copy["plant"],
                          scheduler=cluster["address"], progress=False,
                          out=tmp_path / "reference.parquet")
    got = read_rows(out)
    assert list(got["run_id"]) == list(range(len(specs)))
    assert _rows(got).equals(_rows(reference))
