"""Randomised FMI 2.0 call sequences against one extracted FMU, as a careless or hostile
host would make them (run in a child process by test_fmi_fuzz.py, which catches a crash
or a hang with the seed of the sequence).

``python fmi_fuzz.py FMU_DIR FIRST_SEED COUNT PROGRESS_FILE`` drives COUNT sequences, the
i-th from ``random.Random(FIRST_SEED + i)``, writes the seed being run to PROGRESS_FILE
before each, and prints one JSON line: the contract breaks found (an empty list if none).

The contract checked after every call (issue 12): never fmi2Fatal (or an unknown
status); a call the FMI 2.0 state machine (4.2.4) forbids in the current state returns
fmi2Error; ``delta`` (and every Real output of the plant) finite after every accepted
step (for the plant, until a NaN or infinite input was accepted: it propagates them,
as its C core does); fmi2Instantiate with a bad resource URI, Model Exchange or another GUID returns
NULL; a serialised state written into a larger buffer leaves the rest of the buffer
untouched.
"""

from __future__ import annotations

import ctypes as C
import json
import math
import random
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

OK, WARNING, DISCARD, ERROR, FATAL, PENDING = range(6)
INSTANTIATED, INIT, STEP, TERMINATED, FAILED = "instantiated", "init", "step", "terminated", \
    "error"
DBL_MAX = sys.float_info.max

LOGGER = C.CFUNCTYPE(None, C.c_void_p, C.c_char_p, C.c_int, C.c_char_p, C.c_char_p)
ALLOC = C.CFUNCTYPE(C.c_void_p, C.c_size_t, C.c_size_t)
FREE = C.CFUNCTYPE(None, C.c_void_p)
STEPFIN = C.CFUNCTYPE(None, C.c_void_p, C.c_int)


class Callbacks(C.Structure):
    _fields_ = [("logger", LOGGER), ("allocateMemory", ALLOC), ("freeMemory", FREE),
                ("stepFinished", STEPFIN), ("componentEnvironment", C.c_void_p)]


_libc = C.CDLL(None)
_libc.calloc.restype = C.c_void_p
_libc.calloc.argtypes = [C.c_size_t, C.c_size_t]
_libc.free.argtypes = [C.c_void_p]
MESSAGES: list[tuple[int, bytes]] = []
CB = Callbacks(LOGGER(lambda env, name, st, cat, msg: MESSAGES.append((st, msg or b""))),
               ALLOC(lambda n, s: _libc.calloc(n, s)), FREE(lambda p: _libc.free(p)),
               STEPFIN(0), None)


class FMU:
    """The FMU's binary through ctypes, with its variables from the modelDescription."""

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder)
        md = ET.parse(self.folder / "modelDescription.xml").getroot()
        self.guid = md.get("guid").encode()
        self.ident = md.find("CoSimulation").get("modelIdentifier")
        self.vars = []
        for sv in md.find("ModelVariables"):
            t = [e for e in sv][0]
            self.vars.append(dict(name=sv.get("name"), vr=int(sv.get("valueReference")),
                                  type=t.tag, causality=sv.get("causality", "local"),
                                  min=float(t.get("min")) if t.get("min") else None,
                                  max=float(t.get("max")) if t.get("max") else None))
        lib = C.CDLL(str(self.folder / "binaries" / "linux64" / f"{self.ident}.so"))
        self.lib = lib
        p, i, d, u, b, s = C.c_void_p, C.c_int, C.c_double, C.c_uint, C.c_size_t, C.c_char_p
        sig = {
            "fmi2Instantiate": ([s, i, s, s, C.POINTER(Callbacks), i, i], p),
            "fmi2FreeInstance": ([p], None),
            "fmi2SetupExperiment": ([p, i, d, d, i, d], i),
            "fmi2EnterInitializationMode": ([p], i), "fmi2ExitInitializationMode": ([p], i),
            "fmi2Terminate": ([p], i), "fmi2Reset": ([p], i),
            "fmi2DoStep": ([p, d, d, i], i),
            "fmi2GetFMUstate": ([p, C.POINTER(p)], i), "fmi2SetFMUstate": ([p, p], i),
            "fmi2FreeFMUstate": ([p, C.POINTER(p)], i),
            "fmi2SerializedFMUstateSize": ([p, p, C.POINTER(b)], i),
            "fmi2SerializeFMUstate": ([p, p, C.c_void_p, b], i),
            "fmi2DeSerializeFMUstate": ([p, C.c_void_p, b, C.POINTER(p)], i),
            "fmi2GetStatus": ([p, i, C.POINTER(i)], i),
        }
        for t, ct in (("Real", d), ("Integer", i), ("Boolean", i), ("String", s)):
            sig[f"fmi2Set{t}"] = ([p, C.POINTER(u), b, C.POINTER(ct)], i)
            sig[f"fmi2Get{t}"] = ([p, C.POINTER(u), b, C.POINTER(ct)], i)
        for name, (args, res) in sig.items():
            f = getattr(lib, name)
            f.argtypes, f.restype = args, res
        self.uri = (self.folder / "resources").as_uri().encode()

    def of(self, type_=None, causality=None):
        return [v for v in self.vars if (type_ is None or v["type"] == type_)
                and (causality is None or v["causality"] == causality)]


def _values(rng: random.Random, v: dict, n: int = 1):
    lo = v["min"] if v["min"] is not None else -1e3
    hi = v["max"] if v["max"] is not None else 1e3
    pool = [lo, hi, 0.5 * (lo + hi), lo - 1e-9 * max(1, abs(lo)), hi * (1 + 1e-9) + 1e-12,
            1e308, -1e308, DBL_MAX, -DBL_MAX, 5e-324, -5e-324, 0.0, math.nan, math.inf,
            -math.inf, 1e9, rng.uniform(lo, hi), rng.uniform(lo, hi), rng.uniform(lo, hi)]
    return [rng.choice(pool) for _ in range(n)]


STRINGS = [b"", b"scenarios/none.csv", b"/etc/passwd", b"../../etc/passwd", b"a" * 300,
           b"b" * 5000, b"\xff\xfe\xfd", b"\xc3\x28", b"%s%n%x", b"scenarios/", b"."]
STEPS = [0.04, 0.04, 0.04, 0.08, 0.4, 0.03, 0.0, -0.04, math.nan, math.inf, -math.inf,
         1e6, 1e300, DBL_MAX, 5e-324, 4.0]


class Fuzzer:
    def __init__(self, fmu: FMU) -> None:
        self.f = fmu
        self.breaks: list[str] = []
        self.stats = {"instances": 0, "steps": 0, "states": 0, "refused": 0}

    def check(self, seed: int, what: str, status: int, allowed: bool = True) -> int:
        self.stats["refused"] += status >= DISCARD
        if status not in (OK, WARNING, DISCARD, ERROR):
            self.breaks.append(f"seed {seed}: {what} returned status {status}")
        elif not allowed and status != ERROR:
            self.breaks.append(f"seed {seed}: {what} in the wrong state returned {status}")
        return status

    def instantiate(self, rng: random.Random, seed: int):
        f = self.f
        kind = rng.random()
        if kind < 0.12:                                  # a hostile instantiation
            bad = rng.choice([
                (b"x", 1, f.guid, f.uri), (b"x", 0, f.guid, f.uri),
                (b"x", 1, b"{not-the-guid}", f.uri), (b"x", 1, None, f.uri),
                (b"x", 1, f.guid, None), (b"x", 1, f.guid, b"file:///nonexistent/resources"),
                (b"x", 1, f.guid, f.folder.as_uri().encode()),
                (b"x", 1, f.guid, b"file:" + str(f.folder / "resources").encode()),
                (b"x", 1, f.guid, b"http://example.com/resources"), (None, 1, f.guid, f.uri),
                (b"x", 1, f.guid, b"file:///" + b"a" * 5000)])
            c = f.lib.fmi2Instantiate(bad[0], bad[1], bad[2], bad[3], C.byref(CB), 0,
                                      rng.random() < 0.5)
            accepted = bad[3] is not None and bad[3].startswith(b"file:/") and \
                bad[3].endswith(b"/resources") and b"nonexistent" not in bad[3] and \
                bad[1] == 1 and bad[2] == f.guid and bad[0] is not None and b"aaaa" not in bad[3]
            if c and not accepted:
                self.breaks.append(f"seed {seed}: fmi2Instantiate accepted {bad!r:.200}")
            if c and accepted:
                return c
            if c:
                f.lib.fmi2FreeInstance(c)
            return None
        return f.lib.fmi2Instantiate(b"fuzz", 1, f.guid, f.uri, C.byref(CB), 0,
                                     rng.random() < 0.5)

    def run(self, seed: int) -> None:
        rng = random.Random(seed)
        f = self.f
        c = self.instantiate(rng, seed)
        if not c:
            return
        state = INSTANTIATED
        self.stats["instances"] += 1
        states: list = []
        k, t = 0, 0.0
        reals = f.of("Real")
        outputs = [v for v in reals if v["causality"] == "output"]
        checked = [v for v in outputs if v["name"] == "delta"] if f.ident != "BicyclePlant" \
            else outputs
        inputs = [v for v in reals if v["causality"] == "input"]
        nonfinite_in = False
        try:
            if rng.random() < 0.7:                            # a legal start, mostly
                self.check(seed, "fmi2SetupExperiment",
                           f.lib.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0))
                self.check(seed, "fmi2EnterInitializationMode",
                           f.lib.fmi2EnterInitializationMode(c))
                st = self.check(seed, "fmi2ExitInitializationMode",
                                f.lib.fmi2ExitInitializationMode(c))
                state = STEP if st <= WARNING else FAILED
            for _ in range(rng.randint(3, 60)):
                op = rng.random()
                if state == INSTANTIATED and op < 0.6:
                    op = rng.choice([0.005, 0.05, 0.05])     # mostly move on to init
                if state == INIT and op < 0.5:
                    op = 0.09
                if op < 0.01:                                 # setupExperiment
                    t0 = rng.choice([0.0, 0.0, 1.0, -5.0, math.nan, math.inf, 1e300])
                    st = f.lib.fmi2SetupExperiment(c, 0, 0.0, t0, rng.random() < 0.3, t0 + 20)
                    self.check(seed, "fmi2SetupExperiment", st, state == INSTANTIATED)
                    if st <= WARNING:
                        t, k = t0, 0
                elif op < 0.02 or 0.045 <= op < 0.055:        # enter init
                    st = f.lib.fmi2EnterInitializationMode(c)
                    self.check(seed, "fmi2EnterInitializationMode", st, state == INSTANTIATED)
                    if st <= WARNING:
                        state = INIT
                elif op < 0.03 or 0.085 <= op < 0.095:        # exit init
                    st = f.lib.fmi2ExitInitializationMode(c)
                    self.check(seed, "fmi2ExitInitializationMode", st, state == INIT)
                    if state == INIT:
                        state = STEP if st <= WARNING else FAILED
                elif op < 0.33:                               # set Real
                    # a controller's tuning change redesigns the gain table (seconds): rare
                    others = reals if f.ident == "BicyclePlant" or rng.random() < 0.03 \
                        else outputs
                    pool = inputs if rng.random() < 0.93 else others
                    vs = rng.sample(pool, min(len(pool), rng.randint(1, 6)))
                    vals = [_values(rng, v)[0] for v in vs]
                    if rng.random() < 0.5:                    # mostly sensible values
                        vals = [rng.uniform(v["min"] if v["min"] is not None else -1,
                                            v["max"] if v["max"] is not None else 1)
                                for v in vs]
                    vr = (C.c_uint * len(vs))(*[v["vr"] for v in vs])
                    if rng.random() < 0.05:
                        vr[0] = rng.choice([9999, 2**32 - 1])
                    st = f.lib.fmi2SetReal(c, vr, len(vs), (C.c_double * len(vs))(*vals))
                    self.check(seed, "fmi2SetReal", st, state in (INSTANTIATED, INIT, STEP))
                    if st <= WARNING and not all(math.isfinite(x) for x in vals):
                        nonfinite_in = True     # the plant propagates a NaN delta (by design)
                elif op < 0.40:                               # set Integer/Boolean/String
                    t_ = rng.choice(["Integer", "Boolean", "String"])
                    vs = f.of(t_)
                    if not vs:
                        continue
                    v = rng.choice(vs)
                    vr = (C.c_uint * 1)(v["vr"] if rng.random() < 0.9 else 0)
                    if t_ == "String":
                        val = (C.c_char_p * 1)(rng.choice(STRINGS + [None]))
                        st = f.lib.fmi2SetString(c, vr, 1, val)
                    elif t_ == "Integer":
                        val = (C.c_int * 1)(rng.choice([0, 1, 2, -1, 50, 200, 2**31 - 1,
                                                         -2**31]))
                        st = f.lib.fmi2SetInteger(c, vr, 1, val)
                    else:
                        st = f.lib.fmi2SetBoolean(c, vr, 1, (C.c_int * 1)(rng.choice([0, 1, 7])))
                    self.check(seed, f"fmi2Set{t_}", st, state in (INSTANTIATED, INIT, STEP))
                elif op < 0.80:                               # doStep
                    h = 0.04 if rng.random() < 0.6 else rng.choice(STEPS)
                    tt = t if rng.random() < 0.8 else rng.choice([t + 0.04, math.nan, -1.0])
                    st = f.lib.fmi2DoStep(c, tt, h, 1)
                    self.check(seed, "fmi2DoStep", st, state == STEP)
                    if state == STEP and st <= WARNING:
                        t += h
                        k += 1
                        self.stats["steps"] += 1
                        if not (nonfinite_in and f.ident == "BicyclePlant"):
                            self.outputs_finite(seed, c, checked)
                elif op < 0.86:                               # get Real
                    vs = rng.sample(reals, min(len(reals), 5))
                    vr = (C.c_uint * len(vs))(*[v["vr"] for v in vs])
                    buf = (C.c_double * len(vs))()
                    st = f.lib.fmi2GetReal(c, vr, len(vs), buf)
                    self.check(seed, "fmi2GetReal", st,
                               state in (INIT, STEP, TERMINATED, FAILED))
                elif op < 0.93:                               # states
                    state = self.states(rng, seed, c, states, state)
                    if states and rng.random() < 0.3:
                        s = rng.choice(states)
                        st = f.lib.fmi2SetFMUstate(c, s[0])
                        self.check(seed, "fmi2SetFMUstate", st)
                        if st <= WARNING:
                            state = s[1]
                elif op < 0.95:                               # NULL and garbage states
                    n = C.c_size_t(0)
                    self.check(seed, "fmi2SetFMUstate(NULL)", f.lib.fmi2SetFMUstate(c, None),
                               False)
                    self.check(seed, "fmi2SerializedFMUstateSize(NULL)",
                               f.lib.fmi2SerializedFMUstateSize(c, None, C.byref(n)), False)
                    blob = bytes(rng.randrange(256) for _ in range(rng.randint(0, 64)))
                    s = C.c_void_p()
                    buf = C.create_string_buffer(blob, max(len(blob), 1))
                    st = f.lib.fmi2DeSerializeFMUstate(c, buf, len(blob), C.byref(s))
                    self.check(seed, "fmi2DeSerializeFMUstate(garbage)", st)
                    if st <= WARNING and s.value:
                        self.check(seed, "fmi2SetFMUstate(garbage)",
                                   f.lib.fmi2SetFMUstate(c, s), False)
                        f.lib.fmi2FreeFMUstate(c, C.byref(s))
                elif op < 0.96:                               # terminate
                    st = f.lib.fmi2Terminate(c)
                    self.check(seed, "fmi2Terminate", st, state in (STEP, FAILED))
                    if state in (STEP, FAILED):
                        state = TERMINATED
                elif op < 0.985:                              # reset
                    st = f.lib.fmi2Reset(c)
                    self.check(seed, "fmi2Reset", st)
                    if st <= WARNING:
                        state, t, k = INSTANTIATED, 0.0, 0
                else:                                         # status query
                    v = C.c_int()
                    self.check(seed, "fmi2GetStatus", f.lib.fmi2GetStatus(c, 0, C.byref(v)))
        finally:
            for s in states:
                f.lib.fmi2FreeFMUstate(c, C.byref(s[0]))
            f.lib.fmi2FreeInstance(c)

    def outputs_finite(self, seed: int, c, checked) -> None:
        vr = (C.c_uint * len(checked))(*[v["vr"] for v in checked])
        buf = (C.c_double * len(checked))()
        st = self.f.lib.fmi2GetReal(c, vr, len(checked), buf)
        self.check(seed, "fmi2GetReal", st)
        bad = [v["name"] for v, x in zip(checked, buf) if not math.isfinite(x)]
        if st <= WARNING and bad:
            self.breaks.append(f"seed {seed}: non-finite output {bad[:4]} after a step")

    def states(self, rng: random.Random, seed: int, c, states: list, state: str) -> str:
        """Get, serialise (into a larger buffer), edit, deserialise and set states; returns
        the FMI state after (a restore puts back the state it was taken in)."""
        f = self.f
        s = C.c_void_p()
        st = f.lib.fmi2GetFMUstate(c, C.byref(s))
        self.check(seed, "fmi2GetFMUstate", st)
        if st > WARNING or not s.value:
            return state
        n = C.c_size_t(0)
        self.check(seed, "fmi2SerializedFMUstateSize",
                   f.lib.fmi2SerializedFMUstateSize(c, s, C.byref(n)))
        extra = rng.choice([0, 1, 4096, 1 << 20])
        buf = C.create_string_buffer(b"\xab" * (n.value + extra), n.value + extra)
        st = f.lib.fmi2SerializeFMUstate(c, s, buf, n.value + extra)
        self.check(seed, "fmi2SerializeFMUstate", st)
        if st <= WARNING and extra and buf.raw[n.value:n.value + min(extra, 64)] != \
                b"\xab" * min(extra, 64):
            self.breaks.append(f"seed {seed}: fmi2SerializeFMUstate wrote past the state")
        if st <= WARNING and rng.random() < 0.5:
            data = bytearray(buf.raw[:n.value])
            if rng.random() < 0.5 and len(data) > 10:
                for _ in range(rng.randint(1, 8)):
                    data[rng.randrange(8, len(data))] = rng.randrange(256)
            s2 = C.c_void_p()
            b2 = C.create_string_buffer(bytes(data), max(len(data), 1))
            st = f.lib.fmi2DeSerializeFMUstate(c, b2, len(data), C.byref(s2))
            self.check(seed, "fmi2DeSerializeFMUstate", st)
            if st <= WARNING and s2.value:
                st = self.check(seed, "fmi2SetFMUstate(edited)", f.lib.fmi2SetFMUstate(c, s2))
                f.lib.fmi2FreeFMUstate(c, C.byref(s2))
                states.append((s, state))
                return state                # restored or refused: the same FMI state
        states.append((s, state))
        self.stats["states"] += 1
        return state


def main(argv: list[str]) -> int:
    folder, first, count, progress = Path(argv[0]), int(argv[1]), int(argv[2]), Path(argv[3])
    fz = Fuzzer(FMU(folder))
    for seed in range(first, first + count):
        progress.write_text(str(seed))
        fz.run(seed)
        del MESSAGES[:]
    print(json.dumps({"breaks": fz.breaks[:50], "n": count, **fz.stats}))
    sys.stdout.flush()
    import os
    os._exit(0)        # no interpreter teardown of the embedded FMU (the host's choice)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
