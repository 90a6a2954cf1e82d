"""The sweep's pieces without a cluster of processes: the dataset and its manifest, the
FMU bundle's digest check, the progress line, the client's retries, and what the worker
module imports."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from lanekeep.errors import ManifestError, SweepError
from lanekeep.study import sweep_driver
from lanekeep.study.sweep_driver import Progress, Sink, drive
from lanekeep.study.sweep_store import (
    MANIFEST,
    Dataset,
    differences,
    id_ranges,
    ids_of,
    read_manifest,
    read_rows,
)
from lanekeep.study.sweep_worker import BundleError, FMUBundle, sha256

SRC = Path(__file__).resolve().parents[1] / "src"


def _row(i: int, **kw) -> dict:
    return {"run_id": i, "peak_e_y": 0.1 * i, "completed": True, "error": "", **kw}


def test_run_ids_as_ranges():
    ids = [7, 0, 1, 2, 5, 6, 2]
    assert id_ranges(ids) == [[0, 3], [5, 8]]
    assert ids_of(id_ranges(ids)) == sorted(set(ids))
    assert id_ranges(range(100_000)) == [[0, 100_000]]


def test_parts_are_read_sorted_once_each_and_temporaries_ignored(tmp_path):
    out = tmp_path / "s.parquet"
    ds = Dataset.create(out, {"format": "lanekeep-sweep/1", "runs": 6})
    ds.write([_row(4), _row(1)])
    ds.write([_row(0), _row(5), _row(1)])          # a duplicate run id (two sessions)
    ds.write([])                                   # nothing: no part
    (out / ".part-x-000009-deadbeef.tmp").write_bytes(b"half a part")   # a crash mid-write
    assert len(ds.parts()) == 2
    got = read_rows(out)
    assert list(got["run_id"]) == [0, 1, 4, 5]
    assert got.loc[got["run_id"] == 5, "peak_e_y"].item() == pytest.approx(0.5, abs=0)
    assert ds.done_ids() == {0, 1, 4, 5}
    # pyarrow's discovery skips _manifest.json and .tmp: plain pandas reads the rows too
    assert sorted(pd.read_parquet(out)["run_id"]) == [0, 1, 1, 4, 5]
    ds.consolidate()
    assert len(ds.parts()) == 1 and read_rows(out).equals(got)
    # a single Parquet file (as older sweeps wrote) still reads
    got.to_parquet(tmp_path / "one.parquet", index=False)
    assert read_rows(tmp_path / "one.parquet").equals(got)


def test_create_replaces_a_sweep_and_refuses_foreign_content(tmp_path):
    old = tmp_path / "old.parquet"
    pd.DataFrame([_row(0)]).to_parquet(old, index=False)      # an older single file
    ds = Dataset.create(old, {"format": "lanekeep-sweep/1"})
    assert old.is_dir() and (old / MANIFEST).is_file()
    ds.write([_row(3)])
    Dataset.create(old, {"format": "lanekeep-sweep/1", "runs": 2})   # a new sweep there
    assert read_rows(old).empty and read_manifest(old)["runs"] == 2
    ds = Dataset.create(old, {"format": "lanekeep-sweep/1", "runs": 2})
    ds.write([_row(0)])                              # interrupted after 1 of 2 runs
    with pytest.raises(ManifestError, match=r"unfinished sweep \(1 of 2 runs\): `--resume"):
        Dataset.create(old, {"format": "lanekeep-sweep/1", "runs": 2})
    assert read_rows(old)["run_id"].tolist() == [0]           # its row is still there
    (old / "notes.txt").write_text("mine")
    with pytest.raises(ManifestError, match="notes.txt"):
        Dataset.create(old, {"format": "lanekeep-sweep/1"})
    with pytest.raises(ManifestError, match="no _manifest.json"):
        Dataset.resume(tmp_path / "nothing", {})


def test_sink_keeps_rows_a_failed_flush_did_not_write():
    written, calls = [], []

    def flush(rows):
        calls.append(len(rows))
        if len(calls) == 1:
            raise KeyboardInterrupt                  # Ctrl-C while a part is written
        written.extend(rows)

    sink = Sink(flush, rows=2)
    sink.add(_row(0))
    with pytest.raises(KeyboardInterrupt):
        sink.add(_row(1))                            # the batch is full: flush
    sink.flush()                                     # the driver's finally
    assert [r["run_id"] for r in written] == [0, 1] and calls == [2, 2]


def test_sink_writes_on_time_while_no_row_comes():
    written = []
    sink = Sink(written.append, rows=100, seconds=0.2)
    sink.start()
    try:
        sink.add(_row(0))
        deadline = time.monotonic() + 10.0           # the thread checks every 0.05 s
        while not written and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        sink.stop()
    assert [[r["run_id"] for r in part] for part in written] == [[0]]


def test_manifest_differences_are_named():
    a = {"plan": {"seed": 1, "samples": 4}, "fmus": {"plant": "a" * 64},
         "run_ids": [[0, 16]]}
    b = {"plan": {"seed": 2, "samples": 4}, "fmus": {"plant": "b" * 64},
         "run_ids": [[0, 8]]}
    assert differences(a, b) == ["fmus.plant: aaaaaaaaaaaa... there, bbbbbbbbbbbb... here",
                                 "plan.seed: 1 there, 2 here",
                                 "run_ids: 16 ids there, 8 ids here"]
    assert differences(a, dict(a)) == []


def test_bundle_checks_the_digests_in_its_own_folder(tmp_path):
    class Worker:                                    # what setup reads of a worker
        local_directory = str(tmp_path / "w")

    Path(Worker.local_directory).mkdir()
    archives = {"controller": b"controller bytes", "plant": b"plant bytes"}
    good = FMUBundle(archives)
    good.setup(Worker())
    assert Path(good.folder).parent == Path(Worker.local_directory)
    assert Path(good.paths["plant"]).read_bytes() == b"plant bytes"
    good.teardown(Worker())
    assert not Path(good.folder).exists()
    bad = FMUBundle(archives, {"controller": sha256(b"controller bytes"),
                               "plant": sha256(b"other bytes")})
    with pytest.raises(BundleError, match="plant FMU arrived corrupt"):
        bad.setup(Worker())
    assert list(Path(Worker.local_directory).iterdir()) == []       # nothing left
    with pytest.raises(BundleError, match="needs the archives"):
        FMUBundle({"plant": b"x"})
    assert FMUBundle(archives).name == good.name != bad.name


def test_progress_line_tells_counts_rate_and_time_left(monkeypatch):
    now = [100.0]
    monkeypatch.setattr(sweep_driver.time, "monotonic", lambda: now[0])
    p = Progress(30, done=5, stream=None, window=60.0)
    for k in range(10):                              # 10 rows in 10 s: 1 row/s
        now[0] += 1.0
        p.row(_row(k, completed=k != 3))
    p.retry()
    # 15 of 30 on disk, 15 left at 1 run/s: 15 s
    assert p.line() == ("15/30 runs done (10 in this session), 1 failed, 1 retried, 0 lost; "
                        "1.00 runs/s, 15s left")
    now[0] += 120.0                                  # a stalled cluster: no rate, no estimate
    assert p.line().endswith("0.00 runs/s, ? left")


class FlakyBundle(FMUBundle):
    """A bundle whose run 1 always raises; the others return a row at once."""

    def setup(self, worker=None):
        self.paths = {"controller": "-", "plant": "-"}

    def run(self, task):
        if task["row"]["run_id"] == 1:
            raise OSError("no FMU run-time on this worker")
        return _row(task["row"]["run_id"])


def _drive_flaky(runs: int, **kwargs) -> tuple[list, Progress]:
    """``drive`` over ``runs`` tasks of a FlakyBundle (run 1 always raises), on an
    in-process cluster of one worker; the rows written and the progress."""
    from distributed import Client

    tasks = [{"row": {"run_id": i}} for i in range(runs)]
    rows: list = []
    p = Progress(runs, stream=None)
    with Client(processes=False, n_workers=1, threads_per_worker=1,
                dashboard_address=None) as client, \
            pytest.raises(SweepError, match="1 runs failed .* run 1: OSError: no FMU run-time"):
        drive(client, tasks, FlakyBundle({"controller": b"c", "plant": b"p"}),
              Sink(rows.extend, rows=10), p, retries=2, **kwargs)
    return rows, p


def test_a_failing_task_is_retried_then_lost_without_a_row():
    rows, p = _drive_flaky(4)
    assert sorted(r["run_id"] for r in rows) == [0, 2, 3]      # the others are kept
    assert (p.retried, p.lost, p.done) == (2, 1, 3)


def test_a_failing_batch_is_retried_run_by_run():
    """Runs travel in batches; a batch that raised has each run resubmitted alone, so the
    bad run is lost and its batch-mates are not."""
    rows, p = _drive_flaky(6, batch=4)
    assert sorted(r["run_id"] for r in rows) == [0, 2, 3, 4, 5]
    # batch [0..3] raised: 4 runs resubmitted alone, run 1 once more, then lost
    assert (p.retried, p.lost, p.done) == (5, 1, 5)


@pytest.mark.parametrize("runs, threads, size", [(1, 1, 1), (24, 1, 6), (24, 2, 3),
                                                 (1200, 2, 32), (10_000, 64, 32), (0, 2, 1)])
def test_batch_size_gives_each_thread_about_four_tasks(runs, threads, size):
    from lanekeep.study.sweep_driver import batch_size

    assert batch_size(runs, threads) == size


@pytest.mark.slow                      # a child interpreter: about 1 s
def test_worker_module_imports_no_study_code():
    code = ("import sys, lanekeep.study.sweep_worker; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in "
            "('matplotlib', 'tqdm', 'scipy', 'lxml', 'fmpy') or m in ('lanekeep.study.sweep', "
            "'lanekeep.study.scenarios', 'lanekeep.system.ssp', 'lanekeep.study.report', 'lanekeep.control.vehicle')))")
    res = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True,
                         env={"PYTHONPATH": str(SRC), "PATH": "/usr/bin:/bin"}, timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "[]"
