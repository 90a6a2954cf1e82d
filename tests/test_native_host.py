"""Both FMUs in a plain C host: dlopen(RTLD_LOCAL), clean environment, no preloading."""

import os
import shutil
import subprocess

import numpy as np
import pandas as pd
import pytest
from fmpy import extract, read_model_description
from fmu_helpers import ROOT

from lanekeep.fmi.build import fmi_headers
from lanekeep.sim.loop import Scenario, simulate

HOST_SRC = ROOT / "tests" / "native" / "fmi_host.c"


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.fail("no C compiler: the native-host test needs cc (the FMU build needs it too)")
    exe = tmp_path_factory.mktemp("host") / "fmi_host"
    subprocess.run([cc, "-std=c11", "-O2", "-Wall", "-Werror", "-I", str(fmi_headers()), "-o",
                    str(exe), str(HOST_SRC), "-ldl"], check=True)
    return exe


def host_config(fmus, work):
    lines, vars_ = [], []
    for slot, key in enumerate(("controller", "plant")):
        md = read_model_description(str(fmus[key]))
        d = work / key
        extract(str(fmus[key]), str(d))
        lines.append(f"fmu {slot} {d} {md.coSimulation.modelIdentifier} {md.guid}")
        vars_.append({v.name: v for v in md.modelVariables})
    c, p = vars_
    for n, v in c.items():
        if v.causality == "input":
            lines.append(f"link 1 {p[n].valueReference} 0 {v.valueReference}")
    lines.append(f"link 0 {c['delta'].valueReference} 1 {p['delta'].valueReference}")
    rec = [("true_e_y", 1, p), ("true_e_phi", 1, p), ("delta", 0, c), ("h", 0, c),
           ("delta_star", 0, c)]
    lines += [f"record {slot} {vs[n].valueReference} {n}" for n, slot, vs in rec]
    cfg = work / "host.cfg"
    cfg.write_text("\n".join(lines) + "\n")
    return cfg


def test_c_host_runs_both_fmus_with_a_clean_environment(fmus, host, tmp_path):
    cfg = host_config(fmus, tmp_path)
    # no PYTHONPATH, PYTHONHOME or LD_PRELOAD; the OpenBLAS kernel choice of this process
    # (OPENBLAS_CORETYPE, where the machine sets it) kept, or numpy in the host runs another
    # kernel and the doubles differ in the last bits
    env = {"PATH": "/usr/bin:/bin",
           **{k: v for k, v in os.environ.items() if k.startswith("OPENBLAS_")}}
    res = subprocess.run([str(host), str(cfg), "300", "0.04"], env=env, capture_output=True,
                         text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    out = pd.read_csv(pd.io.common.StringIO(res.stdout))
    lib = simulate(Scenario(stop_time=12.0))
    assert len(out) == len(lib) == 301
    # the same interpreter runs the same code on the same inputs: identical doubles
    for c in ("true_e_y", "true_e_phi", "delta", "h", "delta_star"):
        np.testing.assert_array_equal(out[c].to_numpy(), lib[c].to_numpy(), err_msg=c)
    assert out["true_e_y"].abs().max() > 0.05            # it did drive the curve


def test_loader_reports_a_missing_python(fmus, host, tmp_path):
    cfg = host_config(fmus, tmp_path)
    env = {"PATH": "/usr/bin:/bin", "LANEKEEP_LIBPYTHON": "/nonexistent/libpython3.so"}
    res = subprocess.run([str(host), str(cfg), "3", "0.04"], env=env, capture_output=True,
                         text=True, timeout=120)
    assert res.returncode == 4                  # instantiation refused, no crash
    assert "cannot load /nonexistent/libpython3.so" in res.stderr
