"""Random FMI 2.0 call sequences against a native FMU (run as a child process per batch).

usage: python native_fuzz.py FMU_FILE UNPACKED_DIR SEED COUNT

Each sequence instantiates (sometimes with bad arguments), makes 40 calls drawn from legal
and illegal orders, boundary and non-finite values, wrong value references, odd step
sizes, saved, edited, truncated and foreign states, then frees. Prints one JSON line:
sequences run, calls, statuses seen, and the contract breaks found (a status outside
0..3, a non-finite `delta` after an accepted step). A crash or hang is the parent's to see.
"""

from __future__ import annotations

import ctypes
import json
import math
import random
import sys
from ctypes import byref, c_double, c_int, c_size_t, c_uint
from pathlib import Path

from fuzz_edits import REFUSED, damage
from native_fmu_helpers import Instance, Unpacked, status_of

VALUES = [0.0, 1.0, -1.0, math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, 0.04, 0.02,
          1e9, -1e9, 2.0, 100.0, 1e-6]
#: op codes by weight: steps and sets most often, reset and terminate rarely
OPS = [0, 1, 2] + [3, 4] * 10 + [5, 6, 7] * 3 + [8, 8, 9, 10, 11, 11, 12, 13]
STEPS = [0.04, 0.08, 0.02, 0.05, math.nan, math.inf, -0.04, 0.0, 1e300, 0.04 * 1_000_001,
         5e-324, 1.7976931348623157e308, 0.04 * (1 + 1e-12)]


def fuzz(fmu: Path, unpacked: Path, seed: int, count: int) -> dict:
    rng = random.Random(seed)
    u = Unpacked.__new__(Unpacked)           # already extracted by the parent
    from fmpy import read_model_description
    u.fmu, u.dir = fmu, unpacked
    u.md = read_model_description(str(fmu))
    u.guid, u.identifier = u.md.guid, u.md.coSimulation.modelIdentifier
    u.vr = {v.name: v.valueReference for v in u.md.modelVariables}
    variables = u.md.modelVariables
    nvars = len(variables)
    seen: dict[int, int] = {}
    breaks: list[str] = []
    calls = 0
    for seq in range(count):
        inst = Instance(u, name=f"f{seed}_{seq}", instantiate=False)
        s = inst.slave
        roll = rng.random()
        if roll < 0.05:
            bad = rng.choice([dict(kind=0), dict(guid=b"{x}"), dict(uri=b"file:///nonexistent"),
                              dict(uri=b"nonsense")])
            if inst.raw_instantiate(**bad) is not None:
                breaks.append(f"seed {seed} seq {seq}: instantiate accepted {bad}")
            s.freeLibrary()
            continue
        c = inst.raw_instantiate(logging_on=rng.random() < 0.2)
        if c is None:
            breaks.append(f"seed {seed} seq {seq}: instantiate refused good arguments")
            continue
        inst.c = s.component = c
        states = []
        t = 0.0
        if rng.random() < 0.7:                  # most sequences start with a legal prefix
            for fn in (lambda: s.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0),
                       lambda: s.fmi2EnterInitializationMode(c),
                       lambda: s.fmi2ExitInitializationMode(c)):
                st0 = status_of(fn)
                seen[st0] = seen.get(st0, 0) + 1
        for _ in range(40):
            calls += 1
            op = rng.choice(OPS)
            if op == 0:
                st = status_of(lambda: s.fmi2SetupExperiment(c, rng.random() < 0.2, 1e-6,
                                                              rng.choice([0.0, t, math.nan]),
                                                              rng.random() < 0.2,
                                                              rng.choice([1.0, -1.0, math.inf])))
            elif op == 1:
                st = status_of(lambda: s.fmi2EnterInitializationMode(c))
            elif op == 2:
                st = status_of(lambda: s.fmi2ExitInitializationMode(c))
            elif op in (3, 4):
                h = 0.04 if rng.random() < 0.5 else rng.choice(STEPS)
                st = status_of(lambda: s.fmi2DoStep(c, rng.choice([t, t, t, math.nan, 1e9]), h,
                                                    1))
                if st <= 1:
                    t += h
                    if "delta" in u.vr and u.identifier == "LaneKeepingController":
                        d = (c_double * 1)()
                        s.fmi2GetReal(c, (c_uint * 1)(u.vr["delta"]), 1, d)
                        if not math.isfinite(d[0]):
                            breaks.append(f"seed {seed} seq {seq}: delta = {d[0]}")
            elif op in (5, 6, 7):
                var = variables[rng.randrange(nvars)]
                vr = var.valueReference if rng.random() < 0.95 else rng.choice([nvars, 2**31])
                kind = var.type if rng.random() < 0.9 else rng.choice(["Real", "Integer",
                                                                        "Boolean", "String"])
                vra = (c_uint * 1)(vr)
                if kind == "Real":
                    x = rng.choice(VALUES + [float(var.min or 0), float(var.max or 0),
                                             float(var.start or 0) if var.type == "Real" else 0])
                    st = status_of(lambda: s.fmi2SetReal(c, vra, 1, (c_double * 1)(x)))
                elif kind == "Integer":
                    x = rng.choice([0, 1, -1, 2**31 - 1, -2**31, 5, 100, 101])
                    st = status_of(lambda: s.fmi2SetInteger(c, vra, 1, (c_int * 1)(x)))
                elif kind == "Boolean":
                    st = status_of(lambda: s.fmi2SetBoolean(c, vra, 1, (c_int * 1)(
                        rng.choice([0, 1, 7]))))
                else:
                    text = rng.choice([b"", b"x" * 300, b"../../etc/passwd", b"/etc/passwd",
                                       b"scenarios/test_track_road.csv", b"\xff\xfe"])
                    st = status_of(lambda: s.fmi2SetString(c, vra, 1, (ctypes.c_char_p * 1)(
                        text)))
            elif op == 8:
                var = variables[rng.randrange(nvars)]
                vra = (c_uint * 1)(var.valueReference)
                out = (c_double * 1)() if var.type == "Real" else (c_int * 1)()
                fn = s.fmi2GetReal if var.type == "Real" else s.fmi2GetInteger
                st = status_of(lambda: fn(c, vra, 1, out))
            elif op == 9:
                state = ctypes.c_void_p()
                st = status_of(lambda: s.fmi2GetFMUstate(c, byref(state)))
                if st == 0:
                    states.append(state)
            elif op == 10 and states:
                st = status_of(lambda: s.fmi2SetFMUstate(c, rng.choice(states)))
            elif op == 11 and states:
                state = rng.choice(states)
                n = c_size_t()
                st = status_of(lambda: s.fmi2SerializedFMUstateSize(c, state, byref(n)))
                if st == 0:
                    buf = ctypes.create_string_buffer(n.value + 64)
                    st = status_of(lambda: s.fmi2SerializeFMUstate(c, state, buf,
                                                                  n.value + 64))
                    data = bytearray(buf.raw[:n.value])
                    edit, data = damage(rng, data)
                    new = ctypes.c_void_p()
                    raw = ctypes.create_string_buffer(bytes(data), max(len(data), 1))
                    st = status_of(lambda: s.fmi2DeSerializeFMUstate(c, raw, len(data),
                                                                    byref(new)))
                    if st == 0:
                        if edit in REFUSED:
                            breaks.append(f"seed {seed} seq {seq}: edit {edit} accepted")
                        states.append(new)
            elif op == 12:
                st = status_of(lambda: s.fmi2Reset(c))
                t = 0.0
            else:
                st = status_of(lambda: s.fmi2Terminate(c))
            seen[st] = seen.get(st, 0) + 1
            if st not in (0, 1, 2, 3):
                breaks.append(f"seed {seed} seq {seq}: status {st}")
        for state in states:
            status_of(lambda: s.fmi2FreeFMUstate(c, byref(state)))
        s.fmi2FreeInstance(c)
        s.freeLibrary()
    return {"seed": seed, "sequences": count, "calls": calls, "statuses": seen,
            "breaks": breaks}


if __name__ == "__main__":
    result = fuzz(Path(sys.argv[1]), Path(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]))
    print(json.dumps(result))
