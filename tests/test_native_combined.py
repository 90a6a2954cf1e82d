"""Source FMUs that combine (issue 20): both native FMUs' ``sources/``, each compiled with
``-DFMI2_FUNCTION_PREFIX=<modelIdentifier>_`` as a tool that builds source FMUs into one
executable does, link into ONE shared library, and the coupled pair run through it gives the
numbers of the two shipped binaries bit for bit."""

from __future__ import annotations

import shutil
import struct
import subprocess
import zipfile
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from lanekeep.fmi.binary_inspect import FMI2_COMMON_FUNCTIONS, FMI2_CS_FUNCTIONS, read_elf
from lanekeep.fmi.build import fmi_headers
from lanekeep.fmi.flavors import MODELS, build_native_pair
from lanekeep.fmi.native_build import CFLAGS
from lanekeep.study import cases

#: Each model's core C library keeps its own prefix (the ``lk_*.c`` / ``bp_*.c`` files).
CORE_PREFIX = {"LaneKeepingController": "lk_", "BicyclePlant": "bp_"}
STEPS = 300
DT = 0.04

#: both FMUs' sources compiled into one library (about 12 s): the slow suite
pytestmark = [pytest.mark.slow, pytest.mark.skipif(shutil.which("cc") is None or shutil.which("nm") is None,
                                reason="needs the system cc and nm")]


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    return build_native_pair(tmp_path_factory.mktemp("pair"), cross=False)


@pytest.fixture(scope="module")
def objects(pair, tmp_path_factory) -> dict[str, list[Path]]:
    """modelIdentifier -> its objects, compiled from the FMU's own sources/ (as packed)."""
    out = {}
    for comp, fmu in pair.items():
        ident = MODELS[comp]
        src = tmp_path_factory.mktemp(f"src_{ident}")
        with zipfile.ZipFile(fmu) as z:
            for name in z.namelist():
                if name.startswith("sources/") and not name.endswith("/"):
                    (src / Path(name).name).write_bytes(z.read(name))
        cfiles = sorted(p.name for p in src.glob("*.c"))
        subprocess.run(["cc", *CFLAGS, f"-DFMI2_FUNCTION_PREFIX={ident}_", "-I",
                        str(fmi_headers()), "-I", ".", "-c", *cfiles], cwd=src, check=True,
                       capture_output=True)
        out[ident] = sorted(src.glob("*.o"))
    return out


@pytest.fixture(scope="module")
def combined(objects, tmp_path_factory) -> Path:
    lib = tmp_path_factory.mktemp("combined") / "combined.so"
    res = subprocess.run(["cc", "-shared", "-o", str(lib),
                          *[str(o) for objs in objects.values() for o in objs], "-lm"],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    return lib


def _defined_globals(objs: list[Path]) -> list[str]:
    out = subprocess.run(["nm", "-g", "--defined-only", *map(str, objs)], capture_output=True,
                         text=True, check=True).stdout
    return [line.split()[-1] for line in out.splitlines() if len(line.split()) == 3]


def test_every_external_name_carries_its_model(objects):
    names = {ident: _defined_globals(objs) for ident, objs in objects.items()}
    for ident, syms in names.items():
        stray = [s for s in syms if not (s.startswith(f"{ident}_")
                                         or s.startswith(CORE_PREFIX[ident]))]
        assert not stray, (ident, stray)
        assert f"{ident}_fmi2DoStep" in syms and f"{ident}_fw_log" in syms
        assert len(syms) == len(set(syms))
    a, b = names.values()
    assert not set(a) & set(b)


def test_the_library_exports_both_prefixed_fmi2_interfaces(combined):
    expected = {f"{ident}_{f}" for ident in MODELS.values()
                for f in FMI2_COMMON_FUNCTIONS + FMI2_CS_FUNCTIONS}
    assert read_elf(combined.read_bytes()).exports == expected


class _Prefixed:
    """A loaded library seen through FMPy's eyes: ``fmi2X`` is ``<prefix>fmi2X``."""

    def __init__(self, dll, prefix: str):
        self._dll, self._prefix = dll, prefix

    def __getattr__(self, name):
        return getattr(self._dll, self._prefix + name if name.startswith("fmi2") else name)


class FMU2PrefixedSlave(FMU2Slave):
    """FMPy's FMU2Slave on a library whose fmi2 functions carry a prefix (FMPy picks
    the FMI version of the functions it loads by the class name: FMU2...)."""

    def __init__(self, prefix: str, **kwargs):
        self._prefix = prefix
        super().__init__(**kwargs)

    def _loadFunctions(self) -> None:
        self.dll = _Prefixed(self.dll, self._prefix)
        super()._loadFunctions()


def _closed_loop(pair, folder: Path, library: Path | None) -> tuple[list[bytes], list[float]]:
    """Gauss-Seidel at 40 ms (as lanekeep.system.cosim), the two FMUs loaded from
    ``library`` (prefixed) or from their own binaries: per step the bytes of every Real
    output of both FMUs and the controller's status, and the command delta."""
    fmus = {}
    for comp, fmu in pair.items():
        md = read_model_description(str(fmu))
        unzip = extract(str(fmu), str(folder / comp))
        ident = md.coSimulation.modelIdentifier
        kw = dict(guid=md.guid, unzipDirectory=unzip, modelIdentifier=ident,
                  instanceName=comp)
        slave = FMU2Slave(**kw) if library is None else \
            FMU2PrefixedSlave(f"{ident}_", libraryPath=str(library), **kw)
        fmus[comp] = (slave, {v.name: v for v in md.modelVariables})
    (ctrl, cv), (plant, pv) = fmus["controller"], fmus["plant"]
    params = {"controller": cases.CONTROLLER_SETS["preview_barrier"],
              "plant": cases.PLANT_SETS["paper_road"]}
    for comp, (slave, variables) in fmus.items():
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        for name, value in params[comp].items():
            v = variables[name]
            setter = {"Real": slave.setReal, "Integer": slave.setInteger,
                      "Enumeration": slave.setInteger, "Boolean": slave.setBoolean,
                      "String": slave.setString}[v.type]
            setter([v.valueReference], [value.encode() if isinstance(value, str) else value])
        slave.exitInitializationMode()
    links = [n for n, v in cv.items() if v.causality == "input"
             and n in pv and pv[n].causality == "output"]
    c_in = [cv[n].valueReference for n in links]
    p_out = [pv[n].valueReference for n in links]
    c_rec = [v.valueReference for v in cv.values() if v.causality == "output"
             and v.type == "Real"]
    p_rec = [v.valueReference for v in pv.values() if v.causality == "output"
             and v.type == "Real"]
    status = cv["status"].valueReference
    rows, delta = [], []
    for k in range(STEPS):
        t = k * DT
        ctrl.setReal(c_in, plant.getReal(p_out))
        ctrl.doStep(currentCommunicationPoint=t, communicationStepSize=DT)
        command = ctrl.getReal([cv["delta"].valueReference])
        plant.setReal([pv["delta"].valueReference], command)
        delta.append(command[0])
        reals = ctrl.getReal(c_rec) + plant.getReal(p_rec)
        rows.append(struct.pack(f"<{len(reals)}d", *reals)
                    + struct.pack("<i", *ctrl.getInteger([status])))
        plant.doStep(currentCommunicationPoint=t, communicationStepSize=DT)
    for slave, _ in fmus.values():
        slave.terminate()
        slave.freeInstance()
    return rows, delta


def test_the_coupled_pair_through_one_library_equals_the_two_binaries(pair, combined,
                                                                       tmp_path):
    separate, delta = _closed_loop(pair, tmp_path / "separate", None)
    together, _ = _closed_loop(pair, tmp_path / "together", combined)
    assert len(together) == len(separate) == STEPS
    assert together == separate            # every output of both FMUs, bit for bit
    # it drove into the arc: the steady steering of R = 200 m is (lf + lr)/R = 0.014 rad
    assert max(abs(d) for d in delta) > 0.01
