"""The scenario library: tables committed and current, speeds as specified, and the same
run in-process and through the SSP and FMUs."""

import numpy as np
import pandas as pd
import pytest
from fmu_helpers import PLANT_DIR

from lanekeep.sim.loop import simulate
from lanekeep.study import scenarios
from lanekeep.system import ssp


def test_committed_tables_are_current():
    folder = PLANT_DIR / "scenarios"
    expected = {n: d for spec in scenarios.SCENARIOS.values()
                for n, d in spec.table_files().items()}
    assert sorted(p.name for p in folder.iterdir()) == sorted(expected)
    for name, data in expected.items():
        assert (folder / name).read_bytes() == data, name


@pytest.mark.parametrize("name", ["open_road", "test_track"])
def test_speed_profile_respects_its_limits(name):
    spec = scenarios.get(name)
    s, v = spec.speed_table()
    set_v = np.array([dict(spec.set_speeds).get(a, 0) for a, _ in spec.set_speeds])
    assert v.max() <= set_v.max() + 1e-9
    accel = np.diff(v ** 2) / (2 * np.diff(s))
    assert np.abs(accel).max() <= spec.a_lon_max + 1e-9
    sp, kp = spec.road_table()
    from lanekeep.world.road import tabulated
    road = tabulated(sp, kp)
    k = np.abs(road.curvature(s))
    assert np.all(v ** 2 * k <= spec.a_lat_max + 1e-9)     # slows in curves


def test_open_road_matches_its_description():
    spec = scenarios.get("open_road")
    _, k = spec.road_table()
    assert 1 / np.abs(k[k != 0]).max() == pytest.approx(75.0)
    assert [round(v * 3.6) for _, v in spec.set_speeds] == [32, 50]
    assert {q for _, _, q in spec.outages} == {0.35, 0.0}   # faded, then none


@pytest.mark.slow                       # whole roads through the FMUs
@pytest.mark.parametrize("name", ["open_road", "test_track"])
def test_scenario_through_ssp_equals_library(ssp_package, name):
    fmu = ssp.run_ssp(ssp_package, "preview_barrier", 30.0, plant_parameter_set=name)
    lib = simulate(scenarios.get(name).library_scenario(stop_time=30.0))
    lib["delta_bar"] = lib["delta_bar"].clip(-10.0, 10.0)
    pd.testing.assert_frame_equal(fmu, lib[fmu.columns], check_dtype=False, rtol=0, atol=0)
