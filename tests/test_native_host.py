"""Both FMUs in a plain C host: dlopen(RTLD_LOCAL), clean environment, no preloading."""

import os

import numpy as np
from c_host import CLEAN, PAIR_RECORDS, host_output, pair_lines, run_host, write_config
from native_fmu_helpers import Unpacked

from lanekeep.sim.loop import Scenario, simulate


def host_config(fmus, work):
    """The pair ``fmus`` (controller, plant) extracted into ``work`` and coupled."""
    pair = [Unpacked(fmus[key], work / key) for key in ("controller", "plant")]
    return write_config(pair_lines(*pair), work)


def test_c_host_runs_both_fmus_with_a_clean_environment(fmus, host, tmp_path):
    cfg = host_config(fmus, tmp_path)
    # no PYTHONPATH, PYTHONHOME or LD_PRELOAD; the OpenBLAS kernel choice of this process
    # (OPENBLAS_CORETYPE, where the machine sets it) kept, or numpy in the host runs another
    # kernel and the doubles differ in the last bits
    env = {**CLEAN, **{k: v for k, v in os.environ.items() if k.startswith("OPENBLAS_")}}
    out = host_output(run_host(host, cfg, 300, env=env, timeout=300))
    lib = simulate(Scenario(stop_time=12.0))
    assert len(out) == len(lib) == 301
    # the same interpreter runs the same code on the same inputs: identical doubles
    for c, _ in PAIR_RECORDS:
        np.testing.assert_array_equal(out[c].to_numpy(), lib[c].to_numpy(), err_msg=c)
    assert out["true_e_y"].abs().max() > 0.05            # it did drive the curve


def test_loader_reports_a_missing_python(fmus, host, tmp_path):
    cfg = host_config(fmus, tmp_path)
    env = {**CLEAN, "LANEKEEP_LIBPYTHON": "/nonexistent/libpython3.so"}
    res = run_host(host, cfg, 3, env=env)
    assert res.returncode == 4                  # instantiation refused, no crash
    assert "cannot load /nonexistent/libpython3.so" in res.stderr
