"""The FMU contract, on both flavors (native C99 and pythonfmu) in one parametrised suite.

Each test drives the FMUs through FMPy's low-level FMI 2.0 API (native_fmu_helpers.Instance,
a logger that records every message) or through the orchestrator; ``flavor_fmus`` builds
both flavors once per session; every case holds on both (the pythonfmu flavor's gaps,
refusals logged only with loggingOn and calls in the wrong FMI state, were closed by the
hardening work of issue 12).

The status rules both flavors follow (FMI 2.0, section 2.1.3 and the call-state table of
2.2.7/4.2.4):

* a value the FMU refuses (out of [min, max], non-finite, a fixed parameter after
  initialisation): fmi2Discard, the previous value kept;
* an illegal call (writing an output or a constant, a value reference that does not
  exist, a call in the wrong state, a communication step <= 0 or not finite): fmi2Error;
  any other step is taken (canHandleVariableCommunicationStepSize="true", issue 20;
  tests/test_host_step.py);
* a new tuning that has no stabilising design, found at the next fmi2DoStep: fmi2Warning,
  the step taken on the last valid tuning.
"""

from __future__ import annotations

import math
import re

import pytest
from fmpy import read_model_description
from native_fmu_helpers import DISCARD, ERROR, OK, WARNING, Instance, Unpacked, status_of

from lanekeep.fmi.flavors import FLAVORS

STEP = 0.04


@pytest.fixture(params=FLAVORS)
def flavor(request):
    return request.param


_UNPACKED: dict = {}


@pytest.fixture
def unpacked(flavor_fmus, flavor, tmp_path_factory):
    """component -> Unpacked FMU of this flavor (extracted once per session)."""
    if flavor not in _UNPACKED:
        _UNPACKED[flavor] = {c: Unpacked(p, tmp_path_factory.mktemp(f"{flavor}_{c}"))
                             for c, p in flavor_fmus[flavor].items()}
    return _UNPACKED[flavor]


def drive(ey=0.1, c=0.002, vx=20.0) -> dict:
    """Controller inputs of a car ey to the left of the centre on a curve c, at vx."""
    d = {"left_ey": 1.8 - ey, "right_ey": -1.8 - ey, "left_c": c, "right_c": c,
         "vx": vx, "yaw_rate": vx * c, "vy": 0.0}
    d.update({f"c_preview[{j}]": c for j in range(101)})
    return d


def controller(unpacked, logging_on=True, params=None) -> Instance:
    f = Instance(unpacked["controller"], "ctrl", logging_on=logging_on)
    f.init(params)
    return f


def put(f: Instance, values: dict) -> None:
    for name, v in values.items():
        assert f.set(name, v) == OK, (name, f.messages())


def outputs(f: Instance) -> list:
    return [f.get(v.name) for v in f.u.md.modelVariables if v.causality == "output"]


# ---------------------------------------------------------------- description
def test_both_flavors_share_one_table(flavor_fmus):
    """Same modelIdentifier, names, value references, causalities and types; both handle
    variable communication steps (issue 20)."""
    for comp in ("controller", "plant"):
        mds = {fl: read_model_description(str(flavor_fmus[fl][comp])) for fl in FLAVORS}
        ids = {fl: md.coSimulation.modelIdentifier for fl, md in mds.items()}
        assert len(set(ids.values())) == 1, ids
        tables = {fl: [(v.name, v.valueReference, v.causality, v.variability, v.type)
                       for v in md.modelVariables] for fl, md in mds.items()}
        assert tables["native"] == tables["python"]
        for md in mds.values():
            assert md.coSimulation.canHandleVariableCommunicationStepSize is True
        assert mds["native"].coSimulation.needsExecutionTool is False


# ---------------------------------------------------------------- refused writes
REFUSALS = [          # name, value, status, what the message must say
    ("R", -1.0, DISCARD, r"R = -1(\.0)? refused"),
    ("R", math.nan, DISCARD, r"R = nan refused"),
    ("gamma", math.inf, DISCARD, r"gamma = inf refused"),
    ("e_ym", 0.0, DISCARD, r"e_ym = 0(\.0)? refused"),
    ("N", 101, DISCARD, r"N = 101 refused"),
    ("preview_source", 2, DISCARD, r"preview_source = 2 refused"),
    ("m", 2000.0, DISCARD, r"m is a fixed parameter"),
    ("delta", 0.1, ERROR, r"delta is (an )?output"),
    ("N_max", 50, ERROR, r"N_max is .*constant"),
]


@pytest.mark.parametrize("logging_on", [True, False], ids=["logging", "silent"])
@pytest.mark.parametrize("name,value,status,pattern", REFUSALS,
                         ids=[f"{n}={v}" for n, v, _, _ in REFUSALS])
def test_refused_write_is_logged_and_harmless(request, unpacked, flavor, logging_on, name,
                                              value, status, pattern):
    f = controller(unpacked, logging_on)
    try:
        put(f, drive())
        assert f.step(0.0, STEP) == OK
        before = f.get(name)
        f.clear()
        assert f.set(name, value) == status
        assert any(re.search(pattern, m) for m in f.messages()), f.messages()
        assert f.get(name) == before
        assert f.step(STEP, STEP) == OK          # runs on the last valid values
        assert math.isfinite(f.get("delta"))
    finally:
        f.free()


def test_wrong_value_reference_is_an_error(unpacked, flavor):
    f = controller(unpacked)
    try:
        n = len(f.u.md.modelVariables)
        assert status_of(lambda: f.slave.setReal([n + 5], [1.0])) == ERROR
        assert any("value reference" in m for m in f.messages())
        assert status_of(lambda: f.slave.getReal([n + 5])) == ERROR
        assert f.step(0.0, STEP) == OK
    finally:
        f.free()


def test_refused_retune_is_a_warning_at_the_step(unpacked, flavor):
    f = controller(unpacked)
    try:
        put(f, drive())
        assert f.step(0.0, STEP) == OK
        put(f, {"q_ey": 0.0, "q_ephi": 0.0})     # each in range, together no design
        assert f.step(STEP, STEP) == WARNING
        assert (f.get("q_ey"), f.get("q_ephi")) == (1.0, 1.0)
        assert any("new tuning refused" in m for m in f.messages())
        assert f.step(2 * STEP, STEP) == OK
    finally:
        f.free()


# ---------------------------------------------------------------- delta
BAD_INPUTS = [{"vx": math.nan}, {"yaw_rate": math.inf}, {"vy": -math.inf},
              {"left_ey": math.nan, "right_ey": math.nan}, {"c_preview[7]": math.nan},
              {"left_quality": math.nan}, {"left_ephi": math.inf}]


@pytest.mark.parametrize("bad", BAD_INPUTS, ids=[",".join(b) for b in BAD_INPUTS])
def test_non_finite_inputs_never_reach_delta(unpacked, flavor, bad):
    f = controller(unpacked)
    try:
        for k in range(5):
            put(f, drive())
            assert f.step(k * STEP, STEP) == OK
        good = f.get("delta")
        for k in range(5, 10):
            u = drive()
            u.update(bad)
            put(f, u)
            assert f.step(k * STEP, STEP) in (OK, WARNING)
            d = f.get("delta")
            assert math.isfinite(d) and abs(d) <= f.get("delta_max")
            if any(not math.isfinite(u[n]) for n in ("vx", "yaw_rate", "vy")):
                assert d == good                  # the vehicle state is unknown: held
        put(f, drive())
        assert f.step(10 * STEP, STEP) == OK      # back to normal
        assert math.isfinite(f.get("delta"))
    finally:
        f.free()


def test_delta_within_its_angle_and_rate_limits(unpacked, flavor):
    """Inputs that jump from one edge of the lane to the other every 0.4 s on a 25 m curve,
    with an aggressive tuning: the command saturates, and never leaves the limits."""
    f = controller(unpacked, params={"R": 1.0, "gamma": 50.0})
    try:
        dmax, rate = f.get("delta_max"), f.get("delta_rate_max")
        prev, saturated = 0.0, 0
        for k in range(200):
            ey = 1.5 if (k // 10) % 2 else -1.5
            put(f, drive(ey=ey, c=0.04 if k % 20 < 10 else -0.04, vx=15.0))
            assert f.step(k * STEP, STEP) in (OK, WARNING)
            d = f.get("delta")
            # exact limits: the FMUs clip to delta_max and to prev +- rate*dt; 1e-12 covers
            # the rounding of prev + rate*dt (a few ulp of 0.01 rad)
            assert abs(d) <= dmax
            assert abs(d - prev) <= rate * STEP + 1e-12
            saturated += bool(f.get("saturated"))
            prev = d
        assert saturated > 10                     # the limits were reached, not just kept
    finally:
        f.free()


# ---------------------------------------------------------------- state
def _trace(f: Instance, k0: int, n: int) -> list:
    rows = []
    for k in range(k0, k0 + n):
        put(f, drive(ey=0.3 * math.sin(0.1 * k), c=0.004 * math.cos(0.05 * k)))
        assert f.step(k * STEP, STEP) == OK
        rows.append(outputs(f))
    return rows


@pytest.mark.parametrize("serialise", [False, True], ids=["get_set", "serialise"])
def test_state_round_trip(unpacked, flavor, serialise):
    f = controller(unpacked)
    try:
        _trace(f, 0, 30)
        s = f.slave.getFMUstate()
        if serialise:
            blob = f.serialize(s)
            f.slave.freeFMUstate(s)
            st, s = f.deserialize(blob)
            assert st == OK
        first = _trace(f, 30, 40)
        f.slave.setFMUstate(s)
        second = _trace(f, 30, 40)
        f.slave.freeFMUstate(s)
        assert first == second                    # bit for bit: the same state, same code
        assert len({tuple(r) for r in first}) > 1
    finally:
        f.free()


@pytest.mark.parametrize("how", ["foreign", "truncated"])
def test_foreign_or_truncated_state_refused_nothing_changed(unpacked, flavor, how):
    f = controller(unpacked)
    twin = controller(unpacked)
    plant = Instance(unpacked["plant"], "plant", logging_on=True)
    plant.init()
    try:
        _trace(f, 0, 20)
        _trace(twin, 0, 20)
        if how == "foreign":
            assert plant.step(0.0, STEP) == OK
            ps = plant.slave.getFMUstate()
            blob = plant.serialize(ps)
            plant.slave.freeFMUstate(ps)
        else:
            s = f.slave.getFMUstate()
            full = f.serialize(s)
            f.slave.freeFMUstate(s)
            blob = full[:len(full) // 2]
        f.clear()
        st, s = f.deserialize(blob)
        if st == OK:                               # read, then refused when applied
            st = status_of(lambda: f.slave.setFMUstate(s))
        assert st >= ERROR
        assert f.messages(ERROR) or f.messages(DISCARD), f.log
        # nothing changed: the instance goes on exactly as its twin
        assert _trace(f, 20, 20) == _trace(twin, 20, 20)
    finally:
        for x in (f, twin, plant):
            x.free()


def test_fmi2_reset_restarts(unpacked, flavor):
    f = controller(unpacked)
    try:
        runs = []
        for _ in range(2):
            runs.append(_trace(f, 0, 25))
            assert status_of(lambda: f.slave.reset()) == OK
            f.init()
        assert runs[0] == runs[1]
    finally:
        f.free()


@pytest.mark.slow                       # 8 instances of each FMU
def test_many_instances_in_one_process(unpacked, flavor):
    """12 controllers with different tunings, stepped interleaved, each equal to the same
    tuning run alone; then 30 plant instances created and freed in turn."""
    tunings = [{"R": 100.0 * (i + 1), "N": 10 + 5 * i} for i in range(12)]
    alone = []
    for p in tunings:
        f = controller(unpacked, params=p)
        alone.append(_trace(f, 0, 15))
        f.free()
    many = [controller(unpacked, params=p) for p in tunings]
    together = [[] for _ in many]
    for k in range(15):
        for i, f in enumerate(many):
            together[i] += _trace(f, k, 1)
    for f in many:
        f.free()
    assert together == alone
    assert len({tuple(map(tuple, r)) for r in alone}) == len(tunings)
    for i in range(30):
        p = Instance(unpacked["plant"], f"p{i}")
        p.init()
        assert p.step(0.0, STEP) == OK
        p.free()


# ---------------------------------------------------------------- FMI states
def test_wrong_state_calls_are_errors(request, unpacked, flavor):
    f = Instance(unpacked["controller"], "states", logging_on=True)
    try:
        s = f.slave
        assert f.step(0.0, STEP) == ERROR                       # before initialisation
        assert status_of(lambda: s.exitInitializationMode()) == ERROR
        f.init()
        assert status_of(lambda: s.enterInitializationMode()) == ERROR
        assert status_of(lambda: s.setupExperiment(startTime=0.0)) == ERROR
        assert f.messages(ERROR)
        assert f.step(0.0, STEP) == OK                          # still usable
        assert status_of(lambda: s.terminate()) == OK
        assert f.step(STEP, STEP) == ERROR                      # after fmi2Terminate
    finally:
        f.free()


@pytest.mark.parametrize("h", [0.03, 0.05, 0.02, 0.1, 0.001])
def test_a_step_not_a_multiple_of_dt_is_taken(unpacked, flavor, h):
    """Issue 20 replaces the old refusal (fmi2Error for 0.03, 0.05, 0.02, 0.1): any step is
    taken, the time reached is t + h, and the FMU goes on with other steps after it."""
    for comp in ("controller", "plant"):
        f = Instance(unpacked[comp], comp, logging_on=True)
        f.init()
        try:
            assert f.step(0.0, h) == OK, f.log
            assert f.time() == pytest.approx(h, abs=1e-15)
            assert not f.messages(ERROR)
            assert f.step(h, 2 * STEP) == OK                    # then another step size
            assert f.time() == pytest.approx(h + 2 * STEP, abs=1e-15)
        finally:
            f.free()


@pytest.mark.parametrize("h", [0.0, -STEP, -1e-300, math.nan, math.inf, -math.inf])
def test_a_step_not_positive_or_not_finite_is_refused(unpacked, flavor, h):
    for comp in ("controller", "plant"):
        f = Instance(unpacked[comp], comp, logging_on=True)
        f.init()
        try:
            f.step(0.0, 0.01)                                   # inside a sample interval
            before = outputs(f)
            f.clear()
            assert f.step(0.01, h) == ERROR
            # the reason logged (the pythonfmu flavor's loader refuses it before Python)
            assert any("step" in m and "finite" in m for m in f.messages(ERROR)), f.log
            assert f.time() == pytest.approx(0.01, abs=1e-15) and outputs(f) == before
            assert f.step(0.01, STEP) == OK                     # still usable
        finally:
            f.free()


# ---------------------------------------------------------------- log messages
@pytest.mark.parametrize("value, reason", [(-1.0, "e_ym"), (float("nan"), "e_ym")])
def test_a_host_reading_only_the_format_string_gets_the_reason(flavor_fmus, flavor, value,
                                                               reason):
    """The orchestrator's logger is a ctypes callback: it sees the message argument, not C
    varargs. Both flavors pass the whole text there ('%' doubled), so a refusal's reason
    reaches it (the native framework used to pass "%s" plus the text as an argument)."""
    from lanekeep.errors import CosimError
    from lanekeep.system.cosim import CoSimulation

    fmus = flavor_fmus[flavor]
    with pytest.raises(CosimError) as err:
        CoSimulation(fmus["controller"], fmus["plant"], controller_parameters={"e_ym": value})
    text = str(err.value)
    assert reason in text and "%s" not in text, text


def test_inputs_out_of_range_are_said_once_an_episode(unpacked, flavor):
    """An input outside its declared range makes every step fmi2Warning, but its warning is
    logged when the set of such inputs changes (an episode starts, changes or ends), not
    at each step: a car off the road for 10 s would otherwise log 250 of them."""
    f = controller(unpacked)
    try:
        def steps(k0, n, ey):
            sts = []
            for k in range(k0, k0 + n):
                put(f, {**drive(), "left_ey": ey})
                sts.append(f.step(k * STEP, STEP))
            return sts

        def said(text):
            return sum(text in m for m in f.messages(WARNING) + f.messages(OK))

        assert steps(0, 3, 1.7) == [OK] * 3
        assert steps(3, 4, 50.0) == [WARNING] * 4                  # left_ey: max 10 m
        assert said("outside their declared range") == 1
        text = " ".join(f.messages(WARNING))
        assert "left_ey = 50" in text and "np.float64" not in text, text
        put(f, {**drive(), "left_ey": 50.0, "right_ey": -50.0})     # the set grows: said
        assert f.step(7 * STEP, STEP) == WARNING
        assert said("outside their declared range") == 2
        assert steps(8, 2, 1.7) == [OK] * 2
        assert said("back inside their declared range") == 1
        assert steps(10, 2, 50.0) == [WARNING] * 2                 # a new episode: said
        assert said("outside their declared range") == 3
    finally:
        f.free()


@pytest.mark.parametrize("comp, name, bad", [("controller", "e_ym", -1.0),
                                             ("plant", "road_radius", -1.0)])
def test_a_refused_set_in_initialisation_does_not_poison_it(unpacked, flavor, comp, name, bad):
    """A write refused in initialisation mode (fmi2Discard, the previous value kept) leaves
    the next fmi2ExitInitializationMode and the steps alone: the pythonfmu loader's refusal
    flag was never cleared, so the exit returned fmi2Error and every step was refused."""
    f = Instance(unpacked[comp], comp, logging_on=True)
    try:
        s = f.slave
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        before = f.get(name)
        assert f.set(name, bad) == DISCARD
        assert f.get(name) == before
        assert status_of(lambda: s.exitInitializationMode()) == OK, f.log
        assert f.step(0.0, STEP) == OK, f.log
        assert f.step(STEP, STEP) == OK, f.log
    finally:
        f.free()


@pytest.mark.parametrize("what", ["fifo", "directory"])
@pytest.mark.parametrize("table", ["road_table", "speed_table", "outage_table"])
def test_a_table_that_is_not_a_regular_file_is_refused_at_set_time(unpacked, flavor, what,
                                                                   table):
    """A FIFO or a directory inside resources/ named as a table: refused when set
    (fmi2Discard, "not a regular file"), without blocking. The native plant opened a FIFO
    with fopen, which waits for a writer (for ever); a watchdog opens the FIFO's write end
    after 3 s, so that the old behaviour fails this test instead of hanging it."""
    import os
    import threading
    import uuid

    res = unpacked["plant"].dir / "resources"
    name = f"{what}_{uuid.uuid4().hex[:8]}.csv"
    node = res / name
    if what == "fifo":
        os.mkfifo(node)
    else:
        node.mkdir()
    hung = []

    def watchdog():
        if done.wait(3.0):
            return
        try:                      # succeeds only while a reader blocks in open()
            fd = os.open(node, os.O_WRONLY | os.O_NONBLOCK)
        except OSError:
            return
        hung.append(True)
        os.write(fd, b"0,0\n")
        os.close(fd)

    done = threading.Event()
    dog = threading.Thread(target=watchdog, daemon=True)
    f = Instance(unpacked["plant"], "tables", logging_on=True)
    try:
        dog.start() if what == "fifo" else None
        assert f.set(table, name) == DISCARD, f.log
        done.set()
        assert not hung, "the FMU blocked opening the FIFO"
        assert any("not a regular file" in m for m in f.messages(DISCARD)), f.log
        f.init()
        assert f.get(table) == ""                     # the previous value kept
        assert f.step(0.0, STEP) == OK, f.log
    finally:
        done.set()
        f.free()
        node.rmdir() if what == "directory" else node.unlink()
