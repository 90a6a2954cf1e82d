"""SSP: schema, names against the FMUs, the paper's cases, libcosim and FMPy."""

import zipfile

import numpy as np
import pandas as pd
import pytest
from fmu_helpers import ROOT

from lanekeep.sim.loop import simulate
from lanekeep.study import cases
from lanekeep.study.cases import FIG6_CASES
from lanekeep.study.paper import paper_scenario
from lanekeep.system import ssp
from lanekeep.system.archive import parse_xml


def test_committed_ssp_folder_is_current_and_valid():
    files = cases.ssp_files()
    assert sorted(p.name for p in (ROOT / "ssp").iterdir()) == sorted(files)
    for name, data in files.items():
        assert (ROOT / "ssp" / name).read_bytes() == data, name
        schema = ("SystemStructureDescription.xsd" if name.endswith(".ssd")
                  else "SystemStructureParameterValues.xsd")
        assert ssp.schema_errors(parse_xml(data, name), schema) == [], name
    text = files["SystemStructure.ssd"].decode()
    for prefix in ("ssd:", "ssc:", "ssv:"):           # canonical prefixes (libcosim needs them)
        assert f"<{prefix}" in text or f"xmlns:{prefix[:-1]}" in text
    assert 'unit="m"' in text and "ssd:DefaultExperiment" in text


def test_every_ssd_carries_omsimulators_annotation_beside_osps():
    """OMSimulator takes the system type and master from the system's first ssc:Annotation
    when its type is org.openmodelica, matching the prefixed names oms:Annotations,
    oms:SimulationInformation, oms:FixedStepMaster (its Model.cpp, SystemWC.cpp);
    libcosim takes the step from the OSP annotation of the DefaultExperiment."""
    for name, data in cases.ssp_files().items():
        if not name.endswith(".ssd"):
            continue
        root = parse_xml(data, name)
        first = root.find("ssd:System/ssd:Annotations", ssp.NS)[0]
        assert first.get("type") == "org.openmodelica", name
        assert first.prefix == "ssc"
        oms = first[0]
        assert (oms.prefix, oms.tag.split("}")[1]) == ("oms", "Annotations")
        master = oms.find("oms:SimulationInformation/oms:FixedStepMaster", ssp.NS)
        assert master.get("description") == "oms-ma"
        osp = root.find("ssd:DefaultExperiment//osp:FixedStepAlgorithm", ssp.NS)
        assert float(master.get("stepSize")) == float(osp.get("baseStepSize")) == ssp.STEP


def test_package_checks_clean(ssp_package):
    assert ssp.check_package(ssp_package) == []


def _rewrite(src, dst, name, edit):
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == name:
                data = edit(data)
            zout.writestr(item, data)
    return dst


def test_misspelt_parameter_is_reported(ssp_package, tmp_path):
    bad = _rewrite(ssp_package, tmp_path / "bad.ssp", "resources/pd_barrier.ssv",
                   lambda d: d.replace(b'name="gamma"', b'name="gama"'))
    problems = ssp.check_package(bad)
    assert any("'gama'" in p and "matches no variable" in p for p in problems), problems
    with pytest.raises(ssp.SSPError, match="gama"):
        ssp.run_ssp(bad, "pd_barrier", 0.2)


def test_parameter_that_is_no_item_of_its_enumeration_is_reported(ssp_package, tmp_path):
    """road_direction = 0 is inside the declared [-1, 1] but no item of RoadDirection."""
    def edit(d):
        head, sep, tail = d.partition(b'name="road_direction">')
        return head + sep + tail.replace(b'value="1"', b'value="0"', 1)

    bad = _rewrite(ssp_package, tmp_path / "bad_enum.ssp", "resources/paper_road.ssv", edit)
    problems = ssp.check_package(bad)
    assert any("'road_direction' = 0, not a value of the FMU's enumeration RoadDirection"
               in p for p in problems), problems


def test_integer_connectors_of_enumerations_check_clean(ssp_package):
    """The SSDs keep <ssc:Integer/> connectors for the FMUs' Enumeration status: accepted."""
    with zipfile.ZipFile(ssp_package) as z:
        ssd = z.read("SystemStructure.ssd").decode()
        with z.open("resources/LaneKeepingController.fmu") as f, \
                zipfile.ZipFile(f) as fmu:
            md = fmu.read("modelDescription.xml").decode()
    assert '<Enumeration declaredType="Status"' in md
    assert '<ssd:Connector name="status" kind="output"' in ssd
    assert ssp.check_package(ssp_package) == []


def test_connector_that_matches_nothing_is_reported(ssp_package, tmp_path):
    bad = _rewrite(ssp_package, tmp_path / "bad2.ssp", "SystemStructure.ssd",
                   lambda d: d.replace(b'name="yaw_rate" kind="input"',
                                       b'name="yawrate" kind="input"', 1))
    assert any("yawrate" in p for p in ssp.check_package(bad))


def test_schema_violation_is_reported(ssp_package, tmp_path):
    bad = _rewrite(ssp_package, tmp_path / "bad3.ssp", "SystemStructure.ssd",
                   lambda d: d.replace(b'kind="input"', b'kind="sideways"', 1))
    problems = ssp.check_package(bad)
    assert problems and "does not validate" in problems[0]


def test_unknown_parameter_set_lists_valid_ones(ssp_package):
    with pytest.raises(ssp.SSPError, match="valid: preview, pd, pd_barrier"):
        ssp.run_ssp(ssp_package, "no_such_case", 0.2)


@pytest.mark.parametrize("case", [c if c in ("preview", "pd_barrier") else
                                  pytest.param(c, marks=pytest.mark.slow)
                                  for c in list(FIG6_CASES) + ["tight_bound"]])
def test_paper_cases_through_fmus_equal_library(ssp_package, case):
    fmu = ssp.run_ssp(ssp_package, case, 20.0, plant_parameter_set="paper_road")
    v = cases.CONTROLLER_SETS[case]
    lib = simulate(paper_scenario(20.0).with_tuning(
        q=(v["q_ey"], v["q_dey"], v["q_ephi"], v["q_dephi"]), R=v["R"], N=v["N"],
        e_ym=v["e_ym"], e_phim=v["e_phim"], gamma=v["gamma"], epsilon=v["epsilon"],
        preview_enabled=v["preview_enabled"], barrier_enabled=v["barrier_enabled"],
        preview_source=v["preview_source"]))
    lib["delta_bar"] = lib["delta_bar"].clip(-10.0, 10.0)    # the FMU reports within +-10
    # same code, same inputs, same order of operations: identical doubles
    pd.testing.assert_frame_equal(fmu, lib[fmu.columns], check_dtype=False, rtol=0, atol=0)


def _libcosim_run(package, steps):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_ssp_file(str(package), step_size=40_000_000)   # 0.04 s in ns
    idx = {i.name.decode(): i.index for i in ex.slave_infos()}
    ref = {s: {v.name.decode(): v.reference for v in ex.slave_variables(idx[s])}
           for s in idx}
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    rows = []
    for _ in range(steps):
        ex.step()
        rows.append((obs.last_real_values(idx["plant"], [ref["plant"]["true_e_y"]])[0],
                     obs.last_real_values(idx["controller"], [ref["controller"]["delta"]])[0]))
    return np.array(rows)


@pytest.mark.slow             # libcosim on the default SSD stays fast in test_ssp_cases
@pytest.mark.parametrize("case", ["preview", "pd_barrier"])
def test_libcosim_matches_orchestrator(fmus, tmp_path, case):
    pkg = cases.pack_ssp(ROOT / "ssp", fmus, tmp_path / f"{case}.ssp", first_controller_set=case)
    n = 400
    lc = _libcosim_run(pkg, n)
    jac = ssp.run_ssp(pkg, case, n * 0.04, algorithm="jacobi")
    gs = ssp.run_ssp(pkg, case, n * 0.04)
    # libcosim's observer reads after each step: the values at t_{k+1}. Its fixed-step
    # algorithm is Jacobi, so the orchestrator in Jacobi mode reproduces it exactly (same
    # FMUs, same calls in the same order): tolerance 0.
    np.testing.assert_array_equal(lc[:, 0], jac["true_e_y"].to_numpy()[1:n + 1])
    np.testing.assert_array_equal(lc[:, 1], jac["delta"].to_numpy()[1:n + 1])
    # Gauss-Seidel applies delta_k over [t_k, t_k+1] where Jacobi applies delta_{k-1}. For
    # the preview law that one-step delay moves e_y by about 1.3 cm at the curve entry; the
    # barrier, a switching law held at its edge, settles elsewhere under the delay (PD +
    # barrier: -0.262 m instead of -0.300 m), so only the preview case is bounded here.
    diff = np.abs(lc[:, 0] - gs["true_e_y"].to_numpy()[1:n + 1]).max()
    assert diff > 0.0
    if case == "preview":
        assert diff < 0.03


@pytest.mark.parametrize("package", ["flavor_ssp",            # the native pair: fast
                                     pytest.param("ssp_package", marks=pytest.mark.slow)])
def test_fmpy_simulate_ssp_runs_the_package(package, request):
    from fmpy.ssp.simulation import simulate_ssp
    pkg = request.getfixturevalue(package)
    r = simulate_ssp(str(pkg), stop_time=8.0, step_size=0.04)
    jac = ssp.run_ssp(pkg, None, 8.0, algorithm="jacobi", plant_parameter_set="paper_road")
    ey = r["plant.true_e_y"]
    # FMPy steps first and records after (values at t_{k+1}), Jacobi, with every
    # connector 0.0 before the first step (vx = 0: the controller holds, status 3) and
    # the SSD's parameter bindings not applied (FMU defaults: preview + barrier, which is
    # silent here). After the first sample it is the Jacobi run. Same binary, same calls:
    # 1e-12 is FMPy's own float formatting of the time grid, not the model
    np.testing.assert_allclose(ey[1:], jac["true_e_y"].to_numpy()[2:len(ey) + 1], atol=1e-12)
    assert np.abs(ey).max() > 0.05


def test_a_named_run_checks_only_the_ssds_it_takes_from(flavor_ssp, tmp_path):
    """A name is looked up in every SSD's bindings, but only the SSDs the run takes
    something from are checked (schema, connections, against the FMUs): a connection to
    no connector in pd.ssd stops the runs of pd.ssd's sets and check_package, not the run
    of another case."""
    import zipfile

    from lanekeep.errors import LanekeepError
    from lanekeep.system.ssp import check_package, run_ssp

    damaged = tmp_path / "damaged.ssp"
    with zipfile.ZipFile(flavor_ssp) as src, zipfile.ZipFile(damaged, "w") as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == "pd.ssd":
                data = data.replace(b'endConnector="vx"', b'endConnector="no_such_input"', 1)
                assert b"no_such_input" in data
            dst.writestr(item, data)
    assert len(run_ssp(damaged, "preview_barrier", 0.2)) == 6
    with pytest.raises(LanekeepError, match="pd.ssd.*no_such_input"):
        run_ssp(damaged, "pd", 0.2)
    assert any("pd.ssd" in p and "no_such_input" in p for p in check_package(damaged))

    # an SSD named as the case, whose sets other SSDs bind too: checked as well
    copy = tmp_path / "copy.ssp"
    with zipfile.ZipFile(flavor_ssp) as src, zipfile.ZipFile(copy, "w") as dst:
        for item in src.infolist():
            dst.writestr(item, src.read(item.filename))
        bad = src.read("pd.ssd").replace(b'endConnector="vx"', b'endConnector="no_such_input"',
                                         1)
        dst.writestr("pd_copy.ssd", bad)
    assert len(run_ssp(copy, "pd", 0.2)) == 6                 # pd.ssd itself is whole
    with pytest.raises(LanekeepError, match="pd_copy.ssd.*no_such_input"):
        run_ssp(copy, None, 0.2, case="pd_copy")


def test_a_run_that_names_no_set_reads_only_the_default_ssd(flavor_ssp, tmp_path):
    """run_ssp without a set name reads SystemStructure.ssd alone (the cold start of
    ``lanekeep simulate``); a name is looked up across every SSD, and check_package
    checks them all: a damaged other SSD stops those, not the default run."""
    import zipfile

    from lanekeep.errors import LanekeepError
    from lanekeep.system.ssp import check_package, run_ssp

    damaged = tmp_path / "damaged.ssp"
    with zipfile.ZipFile(flavor_ssp) as src, zipfile.ZipFile(damaged, "w") as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            dst.writestr(item, b"<not an ssd" if item.filename == "pd.ssd" else data)
    assert len(run_ssp(damaged, None, 0.2)) == 6
    with pytest.raises(LanekeepError, match="pd.ssd"):
        run_ssp(damaged, "preview_barrier", 0.2)
    assert any("pd.ssd" in p for p in check_package(damaged))
