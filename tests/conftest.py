import numpy as np
import pytest

from lanekeep.control.vehicle import VehicleParams


@pytest.fixture
def vehicle():
    return VehicleParams()


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    """Both FMUs, built once per test session into a temporary folder."""
    from fmu_helpers import ROOT

    from lanekeep.fmi.build import build_all

    out = tmp_path_factory.mktemp("dist")
    return build_all(out, ROOT)


@pytest.fixture(scope="session")
def ssp_package(fmus, tmp_path_factory):
    """dist/LaneKeeping.ssp, packed from ssp/ and the session's FMUs."""
    from fmu_helpers import ROOT

    from lanekeep.study.cases import pack_ssp

    return pack_ssp(ROOT / "ssp", fmus, tmp_path_factory.mktemp("ssp") / "LaneKeeping.ssp")
