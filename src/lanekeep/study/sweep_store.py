"""A sweep on disk: a Parquet dataset written in parts beside a manifest.

Layout of an output folder ``OUT`` (by convention named ``*.parquet``, as Parquet
datasets are)::

    OUT/_manifest.json           what the sweep is (see manifest_of)
    OUT/part-<session>-<n>.parquet   rows, one part per batch of finished runs

A part is written under a hidden temporary name (``.part-….tmp``), flushed to disk and
renamed with :func:`os.replace`, so a reader (or a resumed sweep) sees whole parts
only, and an interrupted sweep keeps every part it wrote. The leading underscore and
dot keep the manifest and temporary files out of pyarrow's dataset discovery, so
``pandas.read_parquet(OUT)`` also reads the rows; :func:`read_rows` additionally sorts
them by run id and keeps one row per run id, so the result does not depend on the
number of workers, the order of completion or on how many sessions (resumes) wrote it.
When every planned run is on disk the parts are merged into one (:meth:`Dataset.consolidate`).

The manifest records what must match for a resumed sweep to add rows of the same
sweep: the plan (scenario, samples, factors with their ranges, seed, controllers,
latency compensation, stop time), the SHA-256 of the plan's runs, the FMUs' SHA-256
digests, the lanekeep version and the planned run ids (as ranges).
"""

from __future__ import annotations

import hashlib
import json
import os
import uuid
from pathlib import Path

import pandas as pd

from lanekeep import __version__
from lanekeep.errors import ManifestError
from lanekeep.system.atomic import replacing

MANIFEST = "_manifest.json"
FORMAT = "lanekeep-sweep/1"


def id_ranges(ids) -> list[list[int]]:
    """Sorted run ids as ``[[start, stop), ...]`` ranges (a 100,000-run plan is one)."""
    out: list[list[int]] = []
    for i in sorted({int(x) for x in ids}):
        if out and out[-1][1] == i:
            out[-1][1] = i + 1
        else:
            out.append([i, i + 1])
    return out


def ids_of(ranges) -> list[int]:
    """The run ids of :func:`id_ranges`' ranges."""
    return [i for a, b in ranges for i in range(a, b)]


def specs_digest(specs) -> str:
    """SHA-256 of the runs' definitions (the draws, seeds and controllers, in order)."""
    h = hashlib.sha256()
    for s in specs:
        h.update(repr((s.run_id, s.sample, s.scenario, s.controller, s.seed,
                       tuple((n, float(v).hex()) for n, v in s.factors),
                       s.compensate_latency, getattr(s, "stop_time", None))).encode())
    return h.hexdigest()


def manifest_of(specs, fmu_digests: dict[str, str], plan: dict | None = None) -> dict:
    """The manifest of a sweep of ``specs`` on FMUs of ``fmu_digests``.

    Parameters
    ----------
    specs : list of RunSpec
    fmu_digests : dict
        ``{"controller": sha256, "plant": sha256}``.
    plan : dict, optional
        The arguments of :func:`lanekeep.study.sweep.plan` (readable record; the CLI's
        ``--resume`` takes missing options from it). The runs themselves are pinned by
        ``specs_sha256`` whatever ``plan`` holds.
    """
    return {"format": FORMAT, "lanekeep_version": __version__,
            "plan": dict(plan or {}), "fmus": dict(sorted(fmu_digests.items())),
            "runs": len(specs), "run_ids": id_ranges(s.run_id for s in specs),
            "specs_sha256": specs_digest(specs)}


def differences(old: dict, new: dict, prefix: str = "") -> list[str]:
    """Human-readable differences between two manifests (``key: A there, B here``)."""
    out = []
    for k in sorted(set(old) | set(new), key=str):
        a, b = old.get(k, "<absent>"), new.get(k, "<absent>")
        if isinstance(a, dict) and isinstance(b, dict):
            out += differences(a, b, f"{prefix}{k}.")
        elif a != b:
            out.append(f"{prefix}{k}: {_show(k, a)} there, {_show(k, b)} here")
    return out


def _show(key: str, v) -> str:
    if key == "run_ids" and isinstance(v, list):
        return f"{len(ids_of(v))} ids"
    if isinstance(v, str) and len(v) == 64:          # a SHA-256
        return v[:12] + "..."
    return json.dumps(v) if not isinstance(v, str) or v == "<absent>" else repr(v)


def _atomic_write(path: Path, write) -> None:
    """``write(fileobj)`` into a hidden temporary beside ``path``, fsync, rename."""
    with replacing(path) as tmp, open(tmp, "wb") as fh:
        write(fh)
        fh.flush()
        os.fsync(fh.fileno())


def _ours(p: Path) -> bool:
    n = p.name
    return n == MANIFEST or (n.startswith("part-") and n.endswith(".parquet")) or \
        (n.startswith(".") and n.endswith(".tmp"))


class Dataset:
    """The output folder of one sweep (see the module docstring).

    Open it with :meth:`create` (a new sweep) or :meth:`resume` (the same sweep
    continued), then :meth:`write` batches of rows.
    """

    def __init__(self, path) -> None:
        self.path = Path(path)
        self.session = uuid.uuid4().hex[:8]
        self._seq = 0
        self.manifest: dict = {}

    # -- opening -------------------------------------------------------------
    @classmethod
    def create(cls, path, manifest: dict) -> Dataset:
        """A new sweep at ``path``: a finished earlier sweep's files there are removed,
        as is an older single-file result (``*.parquet`` file). An unfinished sweep
        (fewer rows than its manifest's runs) is refused, so that rerunning the command
        of an interrupted sweep does not discard its rows, and so is any other content."""
        ds = cls(path)
        p = ds.path
        if p.is_file():
            if p.suffix != ".parquet":
                raise ManifestError(f"{p} is a file and not a Parquet result: not replaced")
            p.unlink()
        elif p.is_dir():
            foreign = [q.name for q in p.iterdir() if not _ours(q)]
            if foreign:
                raise ManifestError(f"{p} holds files that are not a sweep's "
                                    f"({', '.join(sorted(foreign)[:3])}): choose another --out")
            if (p / MANIFEST).is_file():
                runs = read_manifest(p).get("runs", 0)
                done = len(ds.done_ids())
                if 0 < done < runs:             # rows that would be lost
                    raise ManifestError(f"{p} holds an unfinished sweep ({done} of {runs} "
                                        f"runs): `--resume {p}` continues it; remove the "
                                        "folder to start anew")
            for q in p.iterdir():
                q.unlink()
        p.mkdir(parents=True, exist_ok=True)
        ds.manifest = dict(manifest)
        _atomic_write(p / MANIFEST, lambda fh: fh.write(
            json.dumps(ds.manifest, indent=1).encode()))
        return ds

    @classmethod
    def resume(cls, path, manifest: dict) -> Dataset:
        """The sweep at ``path`` continued; ManifestError unless its manifest equals
        ``manifest`` (the message names every difference)."""
        ds = cls(path)
        old = read_manifest(ds.path)
        diff = differences(old, manifest)
        if diff:
            raise ManifestError(f"{ds.path} holds another sweep; differences: "
                                + "; ".join(diff))
        ds.manifest = old
        return ds

    # -- rows ----------------------------------------------------------------
    def done_ids(self) -> set[int]:
        """Run ids with a row on disk."""
        ids: set[int] = set()
        for part in self.parts():
            ids.update(int(i) for i in pd.read_parquet(part, columns=["run_id"])["run_id"])
        return ids

    def parts(self) -> list[Path]:
        return sorted(self.path.glob("part-*.parquet"))

    def write(self, rows: list[dict]) -> Path | None:
        """One part with ``rows`` (nothing for none), atomically."""
        if not rows:
            return None
        self._seq += 1
        path = self.path / f"part-{self.session}-{self._seq:06d}.parquet"
        df = pd.DataFrame(rows)
        _atomic_write(path, lambda fh: df.to_parquet(fh, index=False))
        return path

    def consolidate(self) -> Path | None:
        """Merge the parts into one (after the last run): written first, then the others
        removed; an interruption in between leaves duplicates, which readers drop."""
        parts = self.parts()
        if len(parts) < 2:
            return parts[0] if parts else None
        df = read_rows(self.path)
        path = self.path / f"part-{self.session}-all.parquet"
        _atomic_write(path, lambda fh: df.to_parquet(fh, index=False))
        for q in parts:
            if q != path:
                q.unlink(missing_ok=True)
        return path


def read_manifest(path) -> dict:
    """The manifest of the sweep folder ``path`` (ManifestError if there is none)."""
    f = Path(path) / MANIFEST
    if not f.is_file():
        raise ManifestError(f"{path} holds no sweep to resume (no {MANIFEST})")
    try:
        m = json.loads(f.read_text())
    except ValueError as exc:
        raise ManifestError(f"{f} is not valid JSON: {exc}") from None
    if not isinstance(m, dict) or m.get("format") != FORMAT:
        raise ManifestError(f"{f} is not a {FORMAT} manifest")
    return m


def read_rows(path) -> pd.DataFrame:
    """A sweep's rows: a dataset folder (parts merged, one row per run id, sorted by run
    id) or a single Parquet file (as older sweeps wrote)."""
    path = Path(path)
    if not path.is_dir():
        return pd.read_parquet(path)
    parts = sorted(path.glob("part-*.parquet"))
    if not parts:
        return pd.DataFrame()
    df = pd.concat([pd.read_parquet(p) for p in parts], ignore_index=True)
    df = df.drop_duplicates("run_id", keep="first").sort_values("run_id", kind="stable")
    return df.reset_index(drop=True)
