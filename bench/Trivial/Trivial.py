"""Trivial FMU for bench/fmu_step.py: y = u, built by the same pipeline as the product FMUs.

It is the floor of what one fmi2DoStep costs with pythonfmu and the lanekeep loader.
"""

import os
import sys

if "lanekeep" in sys.modules:
    sys.modules["lanekeep"].__path__.append(os.path.join(os.path.dirname(__file__), "lanekeep"))

from lanekeep.fmi.slave import SpecSlave  # noqa: E402
from lanekeep.fmi.variables import VarSpec  # noqa: E402

_PYTHONFMU_GLOBALS_RESERVE = (globals(),) * 1024


class Trivial(SpecSlave):
    """y = u."""

    description = "benchmark floor: y = u"
    VARIABLES = (
        VarSpec("last_set_refused", "Integer", "local", None, "refusal flag", min=0, max=1),
        VarSpec("dt", "Real", "parameter", 0.04, "sample time", "s", 0.001, 1.0),
        VarSpec("u", "Real", "input", 0.0, "input", "1", -1e9, 1e9),
        VarSpec("y", "Real", "output", None, "output = input", "1"),
    )

    def build_model(self):
        self.values["y"] = self.input("u")

    def model_step(self, n):
        self.values["y"] = self.input("u")

    def model_state(self):
        return {}

    def restore_model_state(self, state):
        pass
