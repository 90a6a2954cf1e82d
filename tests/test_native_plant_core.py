"""The plant core in C (plant_models/BicyclePlant/native) equals the library.

The core is compiled with the system ``cc`` into a pytest temporary folder and bound with
ctypes. The reference is the library's own FMU slave (:class:`lanekeep.fmi.plant_slave.PlantSlave`,
instantiated in process, no FMU build): both are given the same parameters and tables and
driven by the same delta sequence, and every output of the plant FMU is compared after every
step. Run ``python tests/test_native_plant_core.py`` for the worst differences and the C step
times.
"""

from __future__ import annotations

import ctypes
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
PLANT_DIR = ROOT / "plant_models" / "BicyclePlant"
NATIVE = PLANT_DIR / "native"
CFLAGS = ["-std=c99", "-O2", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror", "-pedantic",
          "-ffp-contract=off"]

#: Equality bound of issue 11 for every output of a step sequence.
TOL = 1e-9


# ------------------------------------------------------------------ the binding
def build(folder: Path) -> Path:
    """Compile every bp_*.c into ``folder``/libbp.so with the system cc."""
    cc = shutil.which("cc")
    if cc is None:
        pytest.fail("no system C compiler (cc): the native flavor needs one")
    out = folder / "libbp.so"
    from lanekeep.fmi.native_build import COMMON_DIR, common_c_files
    from lanekeep.fmi.native_codegen import write_core_sources

    srcs = sorted(str(p) for p in NATIVE.glob("bp_*.c")) + [str(p) for p in common_c_files()]
    srcs += map(str, write_core_sources("BicyclePlant", folder / "generated"))
    subprocess.run(["nice", "-n", "10", cc, *CFLAGS, "-I", str(COMMON_DIR), "-I",
                    str(NATIVE), "-I", str(folder / "generated"), "-o", str(out), *srcs,
                    "-lm"], check=True,
                   capture_output=True, text=True)
    return out


LOG_FN = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_int, ctypes.c_char_p)


def bind(path: Path) -> ctypes.CDLL:
    lib = ctypes.CDLL(str(path))
    vp, cp, sz, d, i = (ctypes.c_void_p, ctypes.c_char_p, ctypes.c_size_t, ctypes.c_double,
                        ctypes.c_int)
    u64, dp = ctypes.c_uint64, ctypes.POINTER(ctypes.c_double)
    sig = {
        "bp_sizeof_params": (sz, []), "bp_sizeof_model": (sz, []),
        "bp_sizeof_state": (sz, []), "bp_sizeof_outputs": (sz, []),
        "bp_output_name": (cp, [i]),
        "bp_params_default": (None, [vp]),
        "bp_params_set": (i, [vp, cp, d, cp, sz]),
        "bp_params_set_table": (i, [vp, i, dp, dp, dp, i, i, cp, sz]),
        "bp_check_params": (i, [vp, cp, sz]),
        "bp_setup": (i, [vp, vp, vp, vp, cp, sz]),
        "bp_do_step": (i, [vp, vp, d, i, vp, LOG_FN, vp]),
        "bp_check_state": (i, [vp, vp, cp, sz]),
        "bp_check_range": (i, [cp, d, d, d, i, i, cp, sz]),
        "bp_repr": (None, [d, cp, sz]),
        "bp_mix64": (u64, [u64]), "bp_stream_key": (u64, [u64, u64]),
        "bp_bits": (u64, [u64, u64]), "bp_uniform": (d, [u64, u64]),
        "bp_normal": (d, [u64, u64]),
        "bp_csv_parse": (i, [cp, sz, i, dp, i, vp, cp, sz]),
        "bp_csv_read": (i, [cp, i, dp, i, vp, cp, sz]),
    }
    for name, (res, args) in sig.items():
        f = getattr(lib, name)
        f.restype, f.argtypes = res, args
    return lib


class CsvInfo(ctypes.Structure):
    _fields_ = [("nrows", ctypes.c_int), ("has_header", ctypes.c_int),
                ("header", (ctypes.c_char * 32) * 8)]


def csv_read(lib, path: Path | None = None, text: bytes | None = None, ncols: int = 2,
             max_rows: int = 4096):
    """(code, reason, rows as an array, header names) from the C reader."""
    out = (ctypes.c_double * (ncols * max_rows))()
    info = CsvInfo()
    why = ctypes.create_string_buffer(256)
    if text is not None:
        rc = lib.bp_csv_parse(text, len(text), ncols, out, max_rows, ctypes.byref(info), why, 256)
    else:
        rc = lib.bp_csv_read(str(path).encode(), ncols, out, max_rows, ctypes.byref(info), why,
                             256)
    rows = np.array(out[:info.nrows * ncols]).reshape(info.nrows, ncols)
    header = ([info.header[k].value.decode() for k in range(ncols)] if info.has_header
              else None)
    return rc, why.value.decode(), rows, header


class Native:
    """One plant instance of the C core: parameters, model, state and outputs buffers."""

    def __init__(self, lib, values: dict, resources: Path = PLANT_DIR) -> None:
        self.lib = lib
        self.p = ctypes.create_string_buffer(lib.bp_sizeof_params())
        self.m = ctypes.create_string_buffer(lib.bp_sizeof_model())
        self.st = ctypes.create_string_buffer(lib.bp_sizeof_state())
        self.out = (ctypes.c_double * (lib.bp_sizeof_outputs() // 8))()
        self.names = [lib.bp_output_name(k).decode() for k in range(len(self.out))]
        self.messages: list[tuple[int, str]] = []
        self._log = LOG_FN(lambda env, level, msg: self.messages.append((level, msg.decode())))
        why = ctypes.create_string_buffer(512)
        lib.bp_params_default(self.p)
        for name, v in values.items():
            if isinstance(v, str):
                if v:
                    self._table(name, resources / v)
                continue
            assert lib.bp_params_set(self.p, name.encode(), float(v), why, 512) == 0, why.value
        self.rc = lib.bp_setup(self.m, self.st, ctypes.addressof(self.out), self.p, why, 512)
        self.why = why.value.decode()

    def _table(self, name: str, path: Path) -> None:
        which, ncols = {"road_table": (0, 2), "speed_table": (1, 2),
                        "outage_table": (2, 3)}[name]
        rc, why, rows, header = csv_read(self.lib, path, ncols=ncols)
        assert rc == 0, why
        over = int(header is not None and header[0] == "s")
        cols = [np.ascontiguousarray(rows[:, k]) for k in range(ncols)] + [None] * (3 - ncols)
        ptrs = [None if c is None else c.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
                for c in cols]
        err = ctypes.create_string_buffer(256)
        assert self.lib.bp_params_set_table(self.p, which, *ptrs, len(rows), over, err, 256) == 0

    def outputs(self) -> dict[str, float]:
        return dict(zip(self.names, self.out))

    def step(self, delta: float, n: int = 1) -> dict[str, float]:
        rc = self.lib.bp_do_step(self.m, self.st, delta, n, ctypes.addressof(self.out),
                                 self._log, None)
        assert rc == 0
        return self.outputs()


# ------------------------------------------------------------------ the library side
class Library:
    """The library's plant slave in process (what the pythonfmu plant FMU runs)."""

    def __init__(self, values: dict) -> None:
        from lanekeep.fmi.plant_slave import PlantSlave
        self.slave = PlantSlave(instance_name="ref", resources=str(PLANT_DIR))
        self.slave.values.update(values)
        self.messages: list[str] = []
        self.slave.note = lambda msg, status=None: self.messages.append(msg)
        self.slave.enter_initialization_mode()
        self.slave.exit_initialization_mode()
        assert self.slave.config_error is None, self.slave.config_error
        self.t = 0.0

    def step(self, delta: float, n: int = 1) -> None:
        s = self.slave
        s.inputs[s.slot["delta"]] = delta
        h = n * s.values["dt"]
        assert s.do_step(self.t, h)
        self.t += h

    def outputs(self, names) -> dict[str, float]:
        return {k: float(self.slave.values[k]) for k in names}


def scenario_values(name: str, **extra) -> tuple[dict, float]:
    from lanekeep.study.scenarios import get
    spec = get(name)
    return {**spec.plant_parameters(), **extra}, spec.duration()


def steering(o: dict, lf_lr: float = 2.85) -> float:
    """A stabilising steering law on the ground truth (the same number goes to both)."""
    return lf_lr * o["curvature"] - 0.08 * o["true_e_y"] - 0.6 * o["true_e_phi"]


def compare(lib, values: dict, duration: float, nan_at: int | None = None,
            double_steps: bool = False) -> dict:
    """Drive library and C with the same deltas; the worst |difference| per output."""
    ref, nat = Library(values), Native(lib, values)
    assert nat.rc == 0, nat.why
    names = nat.names
    worst = dict.fromkeys(names, 0.0)
    a, b = ref.outputs(names), nat.outputs()

    def account():
        for k in names:
            worst[k] = max(worst[k], abs(a[k] - b[k]))

    account()
    k, n_steps = 0, int(round(duration / values.get("dt", 0.04)))
    seen = 0
    while k < n_steps:
        n = 2 if double_steps and k % 7 == 3 else 1
        d = steering(a)
        if nan_at is not None and k == nan_at:
            d = math.nan
        ref.step(d, n)
        b = nat.step(d, n)
        a = ref.outputs(names)
        seen += a["left_quality"] > 0
        account()
        k += n
    assert nat.messages == [(1, m) for m in ref.messages]
    worst["_steps"] = k
    worst["_seen"] = seen
    worst["_end_ey"] = abs(a["true_e_y"])
    return worst


# ------------------------------------------------------------------ fixtures
@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    return bind(build(tmp_path_factory.mktemp("bp_native")))


NOISY = dict(noise_ey=0.02, noise_ephi=0.002, noise_c=2e-5, latency=0.08, dropout=0.15, seed=7)


def _cases():
    paper, T = scenario_values("paper")
    yield "paper model 0", paper, T, {}
    yield "paper model 0 noisy", {**paper, **NOISY}, T, {"nan_at": 40}
    yield "paper model 1 noisy", {**paper, **NOISY, "model": 1}, T, {"double_steps": True}
    yield ("clothoid model 0 lateral force", {**paper, "road_type": 1, "lateral_force": 800.0,
                                              "ey0": 0.3, "ephi0": 0.02, "curvature_scale": 1.5},
           12.0, {})
    yield ("clothoid model 1 lateral force right", {**paper, "model": 1, "road_type": 1,
                                                    "road_direction": -1, "lateral_force": -800.0,
                                                    "ey0": -0.3, "seed": 11, "noise_ey": 0.01},
           12.0, {})
    for name in ("open_road", "test_track"):
        v, T = scenario_values(name)
        yield f"{name} model 1 noisy", {**v, **NOISY}, T, {"nan_at": 100}
        yield f"{name} model 0 noisy", {**v, **NOISY, "model": 0, "seed": 5}, T, \
            {"double_steps": True}


CASES = [c if c[0].startswith("paper") else pytest.param(*c, marks=pytest.mark.slow)
         for c in _cases()]       # the long roads in the slow suite


@pytest.mark.parametrize("label,values,duration,kw", CASES, ids=[c[0] for c in _cases()])
def test_every_output_equals_the_library(lib, label, values, duration, kw):
    worst = compare(lib, values, duration, **kw)
    # the comparison must exercise the camera: markers seen in most steps
    assert worst.pop("_seen") > 0.5 * worst.pop("_steps")
    worst.pop("_end_ey")
    bad = {k: v for k, v in worst.items() if not v <= TOL}
    assert not bad, f"{label}: outputs differ by more than {TOL}: {bad}"


@pytest.mark.parametrize("model", [0, 1])
@pytest.mark.parametrize("dt,latency", [(0.04, 0.08), (0.02, 0.05)])
def test_speed_over_time_stop_and_go_and_outages(lib, tmp_path, model, dt, latency):
    """A speed table over time (header t,vx) through standstill and creeping (the kinematic
    branch of model 1 below 0.5 m/s, RK4 with hundreds of sub-steps just above), an outage
    table written here, another dt (latency 0.05 / 0.02 = 2.5 samples: half to even)."""
    (tmp_path / "speed.csv").write_text("t,vx\n0,0\n1,0.3\n2.5,0.45\n3,0.7\n6,22.5\n9,8\n"
                                        "14,15\n")
    (tmp_path / "out.csv").write_text("s_start,s_end,quality\n# stretches\n"
                                      "30,60,0.5\n80,95,0\n150,170,0.2\n")
    values = {"model": model, "speed_table": str(tmp_path / "speed.csv"),
              "outage_table": str(tmp_path / "out.csv"), **NOISY, "dt": dt, "latency": latency}
    worst = compare(lib, values, 14.0)
    for k in ("_seen", "_steps", "_end_ey"):
        worst.pop(k)
    assert max(worst.values()) <= TOL, worst


def test_state_copy_restores_exactly(lib):
    """The state struct is POD: a memcpy of it continues bit for bit."""
    v, _ = scenario_values("test_track", **NOISY)
    nat = Native(lib, v)
    for _ in range(50):
        nat.step(0.001)
    saved = nat.st.raw
    first = [nat.step(0.002 * math.sin(k / 5.0)) for k in range(60)]
    ctypes.memmove(nat.st, saved, len(saved))
    why = ctypes.create_string_buffer(256)
    assert lib.bp_check_state(nat.m, nat.st, why, 256) == 0
    second = [nat.step(0.002 * math.sin(k / 5.0)) for k in range(60)]
    assert first == second
    bad = bytearray(saved)
    bad[:8] = (-1).to_bytes(8, sys.byteorder, signed=True)       # k < 0
    ctypes.memmove(nat.st, bytes(bad), len(bad))
    assert lib.bp_check_state(nat.m, nat.st, why, 256) != 0 and b"negative" in why.value


# ------------------------------------------------------------------ generator
def test_generator_is_splitmix64_and_equals_the_library(lib):
    from lanekeep.world import counter_rng as r
    # SplitMix64's published test vector (state 1234567): bits(k, n) is its output n + 1
    assert [lib.bp_bits(1234567, n) for n in range(3)] == \
        [6457827717110365317, 3203168211198807973, 9817491932198370423]
    for seed in (0, 1, 7, 2**31 - 1):
        for stream in (r.NOISE, r.DROPOUT):
            key = r.stream_key(seed, stream)
            assert lib.bp_stream_key(seed, stream) == key
            for n in range(200):
                assert lib.bp_bits(key, n) == r.bits(key, n)
                assert lib.bp_uniform(key, n) == r.uniform(key, n)
                assert lib.bp_normal(key, n) == r.normal(key, n)     # same libm: bit equal
    # Box-Muller from the definition, and the moments of 20,000 normals
    key = r.stream_key(3, r.NOISE)
    u1, u2 = r.uniform(key, 10), r.uniform(key, 11)
    assert lib.bp_normal(key, 5) == math.sqrt(-2.0 * math.log(1.0 - u1)) * math.cos(
        2.0 * math.pi * u2)
    z = np.array([lib.bp_normal(key, n) for n in range(20000)])
    # 5 standard errors: sd(mean) = 1/sqrt(n) = 0.0071, sd(var) ~ sqrt(2/n) = 0.010
    assert abs(z.mean()) < 0.036 and abs(z.var() - 1.0) < 0.05
    u = np.array([lib.bp_uniform(key, n) for n in range(20000)])
    assert u.min() >= 0.0 and u.max() < 1.0 and abs(u.mean() - 0.5) < 5 * 0.289 / 141


def test_dropout_and_noise_streams_are_independent(lib):
    """Changing the dropout probability does not move the noise of a seen marker."""
    base = {"model": 0, "noise_ey": 0.05, "seed": 9}
    a = Native(lib, {**base, "dropout": 0.0})
    b = Native(lib, {**base, "dropout": 0.5})
    for _ in range(100):
        oa, ob = a.step(0.0), b.step(0.0)
        if ob["left_quality"] > 0:
            assert oa["left_ey"] == ob["left_ey"]


# ------------------------------------------------------------------ parameters
@pytest.mark.parametrize("name,value,low,high", [("dt", 2.0, 0.001, 1.0),
                                                 ("camera_range", 3.0, 5.0, 200.0),
                                                 ("noise_ey", math.nan, 0.0, 1.0),
                                                 ("lateral_force", -2e5, -1e5, 1e5)])
def test_parameter_refusals_name_the_range_like_the_library(lib, name, value, low, high):
    from lanekeep.errors import ParameterError, check_range
    with pytest.raises(ParameterError) as exc:
        check_range(name, value, low, high)
    p = ctypes.create_string_buffer(lib.bp_sizeof_params())
    lib.bp_params_default(p)
    why = ctypes.create_string_buffer(256)
    assert lib.bp_params_set(p, name.encode(), value, why, 256) == 0
    assert lib.bp_check_params(p, why, 256) != 0
    assert why.value.decode() == str(exc.value)


def test_repr_is_pythons(lib):
    """Messages print numbers as the library's f-strings do (repr)."""
    rng = np.random.default_rng(1)
    vals = [0.0, -0.0, 1.0, 0.1, 5000.0, 1e16, 1.5e16, 1e-5, 1.234e-4, 123456789012345.6,
            2.0 ** 60, -7e-300, 5e-324, math.nan, math.inf, -math.inf]
    vals += list(rng.standard_normal(200) * 10.0 ** rng.integers(-8, 18, 200))
    vals += repr_cases(rng)
    buf = ctypes.create_string_buffer(64)
    for v in vals:
        lib.bp_repr(float(v), buf, 64)
        assert buf.value.decode() == repr(float(v))


def repr_cases(rng) -> list[float]:
    """Where a shortest-digits search can go wrong: powers of two (their rounding interval is
    narrower below: the C searches those digit by digit) and their neighbours, subnormals,
    the extremes, and random doubles over the whole exponent range (the binary search)."""
    out = []
    for k in list(range(-1074, 1024, 7)) + [-1074, -1022, -1, 0, 1, 52, 53, 1023]:
        p = math.ldexp(1.0, k)
        out += [p, -p, math.nextafter(p, math.inf), math.nextafter(p, 0.0)]
    out += [2.2250738585072014e-308, 1.7976931348623157e308, 0.1 + 0.2, 1 / 3, 2 / 3]
    out += list(np.frombuffer(rng.bytes(8 * 2000), dtype=np.float64))
    return [v for v in out if math.isfinite(v)]


@pytest.mark.parametrize("values,reason", [
    ({"road_type": 2}, "road_type 2 needs road_table"),
    ({"latency": 1.0, "dt": 0.001}, "more than the 256 of this build"),
    # the declared range ends where the road grid does (10 km, test_parameter_ranges: the
    # max is accepted), so the grid's own limit is no longer reached from the parameters
    ({"road_length": 2e4}, "road_length must lie in [10, 10000], got 20000.0"),
    ({"road_direction": 0}, "direction must be +1 (left) or -1 (right), got 0"),
    ({"model": 2}, "model must be an integer in [0, 1], got 2"),
    ({"road_s0": 5000.0, "road_length": 4000.0}, "road_s0 must lie in [0, 4000], got 5000.0"),
])
def test_setup_refuses_with_a_reason(lib, values, reason):
    nat = Native(lib, values)
    assert nat.rc != 0 and reason in nat.why, nat.why


def test_unknown_parameter_and_non_integer_are_refused(lib):
    p = ctypes.create_string_buffer(lib.bp_sizeof_params())
    why = ctypes.create_string_buffer(256)
    assert lib.bp_params_set(p, b"nope", 1.0, why, 256) != 0 and b"no parameter nope" in why.value
    assert lib.bp_params_set(p, b"model", 0.5, why, 256) != 0 and b"integer" in why.value


# ------------------------------------------------------------------ CSV reader
def test_csv_reader_equals_read_table_on_the_scenario_tables(lib):
    from lanekeep.fmi.plant_slave import read_table
    for f, cols in [("open_road_road.csv", ("s", "curvature")), ("open_road_speed.csv",
                    ("s", "vx")), ("test_track_outages.csv", ("s_start", "s_end", "quality"))]:
        path = PLANT_DIR / "scenarios" / f
        rc, why, rows, header = csv_read(lib, path, ncols=len(cols))
        assert rc == 0, why
        assert header == list(cols)
        ref = np.column_stack(read_table(path, cols))
        assert np.array_equal(rows, ref)            # strtod and numpy both round correctly


def test_csv_reader_accepts_comments_blank_lines_crlf_and_no_header(lib):
    text = b"# a road\r\n\r\n0, 0.0\r\n  100 ,1e-3 # the arc\r\n250,-2.5E-3"
    rc, why, rows, header = csv_read(lib, text=text)
    assert rc == 0, why
    assert header is None and rows.tolist() == [[0.0, 0.0], [100.0, 1e-3], [250.0, -2.5e-3]]


@pytest.mark.parametrize("text,code,reason", [
    (b"s,curvature\n0,0\n1,2,3\n", 2, "line 3: 3 fields, expected 2"),
    (b"s,curvature\n0,0\n1\n", 2, "line 3: 1 fields, expected 2"),
    (b"0,0\n1,abc\n", 2, "line 2: field 2 'abc' is not a decimal number"),
    (b"0,0\n1,nan\n", 2, "line 2: field 2 'nan' is not a decimal number"),
    (b"0,0\n1,1e999\n", 2, "line 2: field 2 is not finite"),
    (b"0,0\n1,\n", 2, "line 2: field 2 '' is not a decimal number"),
    (b"0,0\n1,0x10\n", 2, "line 2: field 2 '0x10' is not a decimal number"),
    (b"0,0\n1,1\x002\n", 2, "line 2: NUL byte"),
    (b"0,0\n" + b"1" * 2000 + b",1\n", 2, "line 2: line longer than"),
    (b"s,curvature\n# nothing\n\n", 2, "no data rows (3 lines read)"),
    (b"", 2, "no data rows (0 lines read)"),
    (b"s\n0,0\n", 2, "line 1: 1 fields, expected 2"),
    (b"0,0\n1,1\n2,2\n3,3\n", 3, "line 4: more than 3 data rows"),
    (b"s,curvature\n0,0\ns,curvature\n", 2, "line 3: field 1 's' is not a decimal number"),
])
def test_csv_reader_refuses_malformed_text_with_the_line(lib, text, code, reason, tmp_path):
    rc, why, _, _ = csv_read(lib, text=text, max_rows=3)
    assert (rc, why[:len(reason)]) == (code, reason), why
    path = tmp_path / "t.csv"
    path.write_bytes(text)                          # the file reader says the same
    rc, why, _, _ = csv_read(lib, path, max_rows=3)
    assert (rc, why[:len(reason)]) == (code, reason), why


def test_csv_reader_never_reads_past_the_length(lib):
    text = b"0,0\n1,1\n2,2"
    # only the first 7 bytes are given: "0,0\n1,1"; the rest must not be read
    rc, why, rows, _ = csv_read(lib, text=text[:7] + b"9" * 0, ncols=2)
    buf = ctypes.create_string_buffer(text)
    out = (ctypes.c_double * 8)()
    info = CsvInfo()
    w = ctypes.create_string_buffer(128)
    rc = lib.bp_csv_parse(buf, 7, 2, out, 4, ctypes.byref(info), w, 128)
    assert rc == 0 and info.nrows == 2 and list(out[:4]) == [0.0, 0.0, 1.0, 1.0]
    rc, why, _, _ = csv_read(lib, Path("/nonexistent/x.csv"))
    assert rc == 4 and "cannot open /nonexistent/x.csv" in why


# ------------------------------------------------------------------ measurement
def _measure() -> None:                 # pragma: no cover - the figures of the report
    import tempfile
    with tempfile.TemporaryDirectory() as d:
        lib = bind(build(Path(d)))
        overall = 0.0
        for label, values, duration, kw in CASES:
            w = compare(lib, values, duration, **kw)
            steps, seen, ey = w.pop("_steps"), w.pop("_seen"), w.pop("_end_ey")
            k = max(w, key=w.get)
            overall = max(overall, w[k])
            print(f"{label:42s} {steps:5d} steps, seen {seen:5d}, |e_y| at the end {ey:.3f}: worst "
                  f"{w[k]:.3g} ({k})")
        print(f"worst difference over all cases: {overall:.3g}")
        for model in (0, 1):
            v, _ = scenario_values("test_track", **NOISY, model=model)
            nat = Native(lib, v)
            n = 1500
            t0 = time.perf_counter()
            for _ in range(n):
                lib.bp_do_step(nat.m, nat.st, 0.001, 1, ctypes.addressof(nat.out), nat._log, None)
            dt = (time.perf_counter() - t0) / n
            print(f"C bp_do_step, test track, model {model}: {dt * 1e6:.1f} us per step "
                  f"(ctypes call included)")


if __name__ == "__main__":              # pragma: no cover
    sys.path.insert(0, str(ROOT / "src"))
    os.nice(10)
    _measure()


def test_csv_reader_fuzz_under_sanitizers(tmp_path):
    """50,000 mutated tables, each in a heap block of exactly its length, under ASan and
    UBSan: no read past the buffer, no undefined behaviour (skipped without sanitizers)."""
    cc = shutil.which("cc")
    if cc is None:
        pytest.fail("no system C compiler (cc): the native flavor needs one")
    exe = tmp_path / "fuzz"
    r = subprocess.run(["nice", "-n", "10", cc, "-std=c99", "-O1", "-g", "-Wall", "-Wextra",
                        "-Werror", "-fsanitize=address,undefined", "-fno-sanitize-recover=all",
                        "-I", str(NATIVE), str(ROOT / "tests" / "native" / "bp_csv_fuzz.c"),
                        str(NATIVE / "bp_csv.c"), "-lm", "-o", str(exe)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"sanitizers not available: {r.stderr[-200:]}")
    run = subprocess.run([str(exe), "50000"], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    assert "no memory error" in run.stdout


def test_the_core_covers_every_output_of_the_plant_fmu(lib):
    """The outputs come from the variable table, not from the C code's own list."""
    from lanekeep.fmi.variables import N_MAX, PLANT_VARIABLES
    names = [lib.bp_output_name(k).decode() for k in range(lib.bp_sizeof_outputs() // 8)]
    assert sorted(names) == sorted(v.name for v in PLANT_VARIABLES if v.kind == "output")
    assert f"c_preview[{N_MAX}]" in names and lib.bp_output_name(len(names)) is None
