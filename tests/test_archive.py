"""Hostile SSP and FMU archives are refused, and leave nothing behind."""

import os
import stat
import zipfile

import pytest

from lanekeep.system import ssp
from lanekeep.system.archive import ArchiveError, parse_xml, safe_extract

LAUGHS = (b'<?xml version="1.0"?>\n<!DOCTYPE lolz [<!ENTITY lol "lol">'
          b'<!ENTITY lol2 "&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;">'
          b'<!ENTITY lol3 "&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;">]>\n')
EXTERNAL = (b'<?xml version="1.0"?>\n<!DOCTYPE x [<!ENTITY ext SYSTEM "file:///etc/passwd">]>\n')


def _zip(path, entries, links=()):
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in entries.items():
            z.writestr(name, data)
        for name, target in links:
            info = zipfile.ZipInfo(name)
            info.external_attr = (stat.S_IFLNK | 0o777) << 16
            z.writestr(info, target)
    return path


def _variant(good, path, replace=None, extra=None, links=()):
    with zipfile.ZipFile(good) as z:
        entries = {n: z.read(n) for n in z.namelist()}
    for name, fn in (replace or {}).items():
        entries[name] = fn(entries[name])
    entries.update(extra or {})
    return _zip(path, entries, links)


HOSTILE = {
    "dotdot": dict(extra={"../../evil.txt": b"escaped"}),
    "absolute": dict(extra={"/tmp/lanekeep_evil_abs.txt": b"escaped"}),
    "symlink": dict(links=[("resources/passwd", "/etc/passwd")]),
    "bomb": dict(extra={"resources/zeros.bin": bytes(40 << 20)}),
    "dtd_in_ssd": dict(replace={"SystemStructure.ssd": lambda d: LAUGHS + d.split(b"?>", 1)[1]}),
    "external_entity_in_ssv": dict(replace={"resources/pd.ssv":
                                            lambda d: EXTERNAL + d.split(b"?>", 1)[1]}),
}


@pytest.mark.parametrize("kind", sorted(HOSTILE))
def test_hostile_ssp_refused_and_clean(ssp_package, tmp_path, watch_tmp, kind):
    bad = _variant(ssp_package, tmp_path / f"{kind}.ssp", **HOSTILE[kind])
    problems = ssp.check_package(bad)
    assert len(problems) == 1
    assert any(w in problems[0] for w in ("'..'", "absolute", "symbolic link", "ratio", "DTD")), \
        problems
    with pytest.raises((ArchiveError, ssp.SSPError)):
        ssp.run_ssp(bad, "pd", 0.2)
    assert list(watch_tmp.iterdir()) == []           # temporary folders removed
    assert not (tmp_path.parent / "evil.txt").exists()
    assert not (tmp_path / "evil.txt").exists()
    assert not os.path.exists("/tmp/lanekeep_evil_abs.txt")      # the absolute entry


@pytest.mark.parametrize("kind", ["dotdot", "symlink", "bomb", "dtd"])
def test_hostile_fmu_refused_by_the_orchestrator(fmus, tmp_path, watch_tmp, kind):
    from lanekeep.system.cosim import CoSimulation
    spec = dict(HOSTILE.get(kind, {}))
    if kind == "dtd":
        spec = dict(replace={"modelDescription.xml": lambda d: LAUGHS + d.split(b"?>", 1)[1]})
    bad = _variant(fmus["controller"], tmp_path / "bad.fmu", **spec)
    with pytest.raises(ArchiveError):
        CoSimulation(bad, fmus["plant"])
    assert list(watch_tmp.iterdir()) == []


def test_extract_refuses_before_writing(tmp_path):
    bad = _zip(tmp_path / "a.zip", {"ok.txt": b"fine", "sub/../../x.txt": b"no"})
    with pytest.raises(ArchiveError, match="'..'"):
        safe_extract(bad, tmp_path / "out")
    assert not (tmp_path / "out").exists() and not (tmp_path / "x.txt").exists()
    dup = _zip(tmp_path / "d.zip", {"a.txt": b"1", "A.TXT": b"2"})
    with pytest.raises(ArchiveError, match="twice"):
        safe_extract(dup, tmp_path / "out2")
    (tmp_path / "n.zip").write_bytes(b"not a zip")
    with pytest.raises(ArchiveError, match="not a readable zip"):
        safe_extract(tmp_path / "n.zip", tmp_path / "out3")


def test_xml_parser_refuses_dtds_and_bad_syntax():
    for doc in (LAUGHS + b"<a>&lol3;</a>", EXTERNAL + b"<a>&ext;</a>"):
        with pytest.raises(ArchiveError, match="DTD"):
            parse_xml(doc, "x.xml")
    with pytest.raises(ArchiveError, match="malformed"):
        parse_xml(b"<a><b></a>", "x.xml")
    assert parse_xml(b"<a x='1'/>", "x.xml").get("x") == "1"


def test_orchestrator_opens_each_fmu_archive_once(fmus, monkeypatch, watch_tmp):
    """Each FMU is opened, checked and extracted from one open zip: not reopened (and its
    members checked again) for the extraction."""
    from pathlib import Path

    from lanekeep.system import archive
    from lanekeep.system.cosim import CoSimulation

    opened = []
    real = archive.open_zip

    def counting(path, kind):
        opened.append(Path(path).name)
        return real(path, kind)

    monkeypatch.setattr(archive, "open_zip", counting)
    with CoSimulation(fmus["controller"], fmus["plant"]) as sim:
        assert sim.ctrl.vars and sim.plant.vars
    assert sorted(opened) == sorted(Path(fmus[k]).name for k in ("controller", "plant"))
    assert list(watch_tmp.iterdir()) == []
