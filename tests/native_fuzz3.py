"""Random FMI 3.0 call sequences against a native FMI 3.0 FMU (run as a child process per
batch by test_native_fuzz.py, which sees a crash or a hang with its seed).

usage: python native_fuzz3.py UNPACKED_DIR SEED COUNT

Each sequence instantiates (sometimes with bad arguments: another token, no resources,
event mode, intermediate variables, Model Exchange), makes 40 calls drawn from legal and
illegal orders: every accessor type against every value reference (arrays with the right
and a wrong nValues, elements inside an array, time, unknown references), boundary and
non-finite values, NULL arrays, odd steps, NULL DoStep outputs, saved, damaged, truncated and
foreign states, the unsupported interfaces; then frees. Prints one JSON line: sequences,
calls, statuses seen, refusals and the contract breaks found: a status outside 0..3, a
refusal (Discard or Error) without a message, a non-finite ``delta`` after an accepted
controller step, a damaged state accepted, an instantiation with bad arguments accepted.
"""

from __future__ import annotations

import ctypes as C
import json
import math
import random
import sys
from pathlib import Path

from fmpy import platform_tuple, read_model_description, sharedLibraryExtension
from fuzz_edits import REFUSED, damage

LOG = C.CFUNCTYPE(None, C.c_void_p, C.c_int, C.c_char_p, C.c_char_p)
VALUES = [0.0, 1.0, -1.0, math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, 0.04, 2.0,
          100.0, 1e9, 1e-6]
INTS = [0, 1, -1, 2, 4, 5, 100, 101, 2**31 - 1, -2**31, 2**40, -2**63]
STRINGS = [b"", b"x" * 300, b"../../etc/passwd", b"/etc/passwd", b"scenarios/test_track_road.csv",
           b"\xff\xfe", None]
STEPS = [0.04, 0.04, 0.08, 0.02, 0.01, 0.025, 0.05, math.nan, math.inf, -0.04, 0.0, 1e300,
         0.04 * 1_000_001, 5e-324, 0.04 * (1 + 1e-12)]
#: accessor suffix -> ctypes element type
ACCESS = {"Float64": C.c_double, "Int32": C.c_int32, "Int64": C.c_int64, "Boolean": C.c_bool,
          "String": C.c_char_p, "Float32": C.c_float, "UInt8": C.c_uint8, "UInt64": C.c_uint64}
UNSUPPORTED = ["fmi3EnterEventMode", "fmi3EnterConfigurationMode", "fmi3ExitConfigurationMode",
               "fmi3EvaluateDiscreteStates", "fmi3EnterStepMode", "fmi3EnterContinuousTimeMode"]
ELEMENT_ACCESS = {"Float64": "Float64", "Int32": "Int32", "Enumeration": "Int64",
                  "Boolean": "Boolean", "String": "String"}


def fuzz(folder: Path, seed: int, count: int) -> dict:
    rng = random.Random(seed)
    md = read_model_description(str(folder))
    ident = md.coSimulation.modelIdentifier
    lib = C.CDLL(str(folder / "binaries" / platform_tuple / (ident + sharedLibraryExtension)))
    p, d, b, u, z = C.c_void_p, C.c_double, C.c_bool, C.c_uint32, C.c_size_t
    lib.fmi3InstantiateCoSimulation.restype = p
    lib.fmi3InstantiateCoSimulation.argtypes = [C.c_char_p, C.c_char_p, C.c_char_p, b, b, b, b,
                                                C.POINTER(u), z, p, LOG, p]
    lib.fmi3InstantiateModelExchange.restype = p
    lib.fmi3InstantiateModelExchange.argtypes = [C.c_char_p, C.c_char_p, C.c_char_p, b, b, p,
                                                 LOG]
    lib.fmi3FreeInstance.argtypes = [p]
    lib.fmi3EnterInitializationMode.argtypes = [p, b, d, d, b, d]
    lib.fmi3DoStep.argtypes = [p, d, d, b, p, p, p, p]
    for name in ("fmi3ExitInitializationMode", "fmi3Terminate", "fmi3Reset", *UNSUPPORTED):
        getattr(lib, name).argtypes = [p]
    for name in ("fmi3GetFMUState", "fmi3FreeFMUState"):
        getattr(lib, name).argtypes = [p, C.POINTER(p)]
    lib.fmi3SetFMUState.argtypes = [p, p]
    lib.fmi3SerializedFMUStateSize.argtypes = [p, p, C.POINTER(z)]
    lib.fmi3SerializeFMUState.argtypes = [p, p, p, z]
    lib.fmi3DeserializeFMUState.argtypes = [p, p, z, C.POINTER(p)]
    for suffix in ACCESS:
        for kind in ("Get", "Set"):
            getattr(lib, f"fmi3{kind}{suffix}").argtypes = [p, p, z, p, z]
    variables = [v for v in md.modelVariables]
    size = {v.name: (int(v.dimensions[0].start) if v.dimensions else 1) for v in variables}
    nvr = max(v.valueReference for v in variables) + 1
    messages: list[tuple[int, bytes]] = []
    logger = LOG(lambda env, st, cat, msg: messages.append((st, msg or b"")))
    resources = (str(folder / "resources") + "/").encode()
    token = md.guid.encode()
    seen: dict[int, int] = {}
    breaks: list[str] = []
    calls = refusals = 0

    def check(where: str, st: int, before: int) -> None:
        nonlocal refusals
        seen[st] = seen.get(st, 0) + 1
        if st not in (0, 1, 2, 3):
            breaks.append(f"{where}: status {st}")
        if st >= 2:
            refusals += 1
            if not any(s >= st for s, _ in messages[before:]):
                breaks.append(f"{where}: status {st} without a message")

    for seq in range(count):
        where = f"seed {seed} seq {seq}"
        roll = rng.random()
        if roll < 0.06:
            which = rng.choice(["token", "res", "event", "req", "me"])
            bad = {"token": dict(token=b"{nope}"), "res": dict(res=rng.choice(
                [None, b"/nonexistent/", b"/tmp/"])), "event": dict(event=True),
                "req": dict(req=2), "me": {}}[which]
            a = {**dict(token=token, res=resources, event=False, req=0), **bad}
            if which == "me":
                c = lib.fmi3InstantiateModelExchange(b"me", token, resources, False, False,
                                                     None, logger)
            else:
                reqs = (u * 2)(0, 1)
                c = lib.fmi3InstantiateCoSimulation(b"bad", a["token"], a["res"], False, False,
                                                    a["event"], False, reqs, a["req"], None,
                                                    logger, None)
            if c:
                breaks.append(f"{where}: instantiate accepted {which}")
                lib.fmi3FreeInstance(c)
            continue
        c = lib.fmi3InstantiateCoSimulation(f"f{seed}_{seq}".encode(), token, resources, False,
                                            rng.random() < 0.2, False, rng.random() < 0.5,
                                            None, 0, None, logger, None)
        if not c:
            breaks.append(f"{where}: instantiate refused good arguments")
            continue
        states: list[C.c_void_p] = []
        t = 0.0
        if rng.random() < 0.7:
            before = len(messages)
            check(where, lib.fmi3EnterInitializationMode(c, False, 0.0, 0.0, False, 0.0),
                  before)
            before = len(messages)
            check(where, lib.fmi3ExitInitializationMode(c), before)
        for _ in range(40):
            calls += 1
            op = rng.choice([0, 1, 2, 3, 3, 3, 3, 4, 4, 4, 4, 5, 5, 6, 7, 8, 9, 10, 11])
            before = len(messages)
            if op == 0:
                st = lib.fmi3EnterInitializationMode(c, rng.random() < 0.2,
                                                     rng.choice([1e-6, -1.0, math.nan]),
                                                     rng.choice([0.0, t, math.nan]),
                                                     rng.random() < 0.2,
                                                     rng.choice([1.0, -1.0, math.inf]))
            elif op == 1:
                st = lib.fmi3ExitInitializationMode(c)
            elif op == 2:
                st = lib.fmi3GetFMUState(c, None) if rng.random() < 0.5 else \
                    getattr(lib, rng.choice(UNSUPPORTED))(c)
            elif op == 3:
                h = 0.04 if rng.random() < 0.5 else rng.choice(STEPS)
                outs = [C.c_bool(), C.c_bool(), C.c_bool(), C.c_double()]
                ptrs = [C.byref(o) for o in outs]
                if rng.random() < 0.05:
                    ptrs[rng.randrange(4)] = None
                st = lib.fmi3DoStep(c, rng.choice([t, t, t, math.nan, 1e9]), h, True, *ptrs)
                if st <= 1:
                    t += h
                    if ident == "LaneKeepingController":
                        out = (C.c_double * 1)()
                        lib.fmi3GetFloat64(c, (u * 1)(next(v.valueReference for v in variables
                                                           if v.name == "delta")), 1, out, 1)
                        if not math.isfinite(out[0]):
                            breaks.append(f"{where}: delta = {out[0]}")
            elif op in (4, 5):
                var = rng.choice(variables)
                vr = var.valueReference if rng.random() < 0.85 else rng.choice(
                    [var.valueReference + 1, nvr, 2**31, 2**32 - 1])
                suffix = ELEMENT_ACCESS[var.type] if rng.random() < 0.85 else \
                    rng.choice(list(ACCESS))
                n = size[var.name] if rng.random() < 0.9 else rng.choice([0, 1, 2, 100, 102])
                ct = ACCESS[suffix]
                if op == 4:
                    pool = {"Float64": VALUES + [float(var.min or 0.0), float(var.max or 0.0)],
                            "Float32": VALUES, "String": STRINGS,
                            "Boolean": [True, False]}.get(suffix, INTS)
                    vals = []
                    for _ in range(n):
                        x = rng.choice(pool)
                        if ct in (C.c_int32, C.c_uint8):
                            x = int(x) & 0x7f if ct is C.c_uint8 else max(-2**31, min(2**31 - 1,
                                                                                     x))
                        elif ct is C.c_uint64:
                            x = abs(int(x)) % 2**64
                        vals.append(x)
                    arr = (ct * max(n, 1))(*vals)
                    st = getattr(lib, f"fmi3Set{suffix}")(c, (u * 1)(vr), 1, arr if rng.random() < 0.97
                                                 else None, n)
                else:
                    arr = (ct * max(n, 1))()
                    st = getattr(lib, f"fmi3Get{suffix}")(c, (u * 1)(vr), 1, arr, n)
            elif op == 6:
                state = C.c_void_p()
                st = lib.fmi3GetFMUState(c, C.byref(state))
                if st == 0:
                    states.append(state)
            elif op == 7 and states:
                st = lib.fmi3SetFMUState(c, rng.choice(states))
            elif op == 8 and states:
                state = rng.choice(states)
                n = C.c_size_t()
                st = lib.fmi3SerializedFMUStateSize(c, state, C.byref(n))
                if st == 0:
                    buf = C.create_string_buffer(n.value + 8)
                    st = lib.fmi3SerializeFMUState(c, state, buf, rng.choice([n.value + 8,
                                                                              n.value, 16]))
                    data = bytearray(buf.raw[:n.value])
                    edit, data = damage(rng, data)
                    check(where, st, before)
                    before = len(messages)
                    new = C.c_void_p()
                    raw = C.create_string_buffer(bytes(data), max(len(data), 1))
                    st = lib.fmi3DeserializeFMUState(c, raw, len(data), C.byref(new))
                    if st == 0:
                        if edit in REFUSED:
                            breaks.append(f"{where}: state edit {edit} accepted")
                        states.append(new)
            elif op == 9:
                st = lib.fmi3Reset(c)
                t = 0.0
            elif op == 10:
                st = lib.fmi3Terminate(c)
            else:
                st = lib.fmi3EnterInitializationMode(c, False, 0.0, 0.0, False, 0.0)
            check(where, st, before)
        for state in states:
            lib.fmi3FreeFMUState(c, C.byref(state))
        lib.fmi3FreeInstance(c)
    return {"seed": seed, "sequences": count, "calls": calls, "statuses": seen,
            "refusals": refusals, "breaks": breaks}


if __name__ == "__main__":
    print(json.dumps(fuzz(Path(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]))))
