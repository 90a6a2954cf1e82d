"""The signal names of a closed-loop record, one column each (in-process and FMU runs alike).

Kept apart from :mod:`lanekeep.sim.loop` so that the co-simulation master and a sweep
worker name their columns, and check a run's length, without importing the in-process
library (scipy).
"""

from lanekeep.errors import ParameterError

COLUMNS = ("time", "s", "curvature", "true_e_y", "true_e_phi", "vx", "yaw_rate", "vy", "X", "Y",
           "psi", "a_y", "delta", "steering_wheel_angle", "delta_star", "delta_feedback",
           "delta_feedforward", "delta_bar", "h", "barrier_active", "saturated", "status",
           "e_y", "de_y", "e_phi", "de_phi")


def check_record_fits(name: str, stop_time: float, n_steps: int, dt: float,
                      columns: int = len(COLUMNS)) -> None:
    """Refuse a run whose record (``n_steps + 1`` rows of ``columns`` float64 values,
    preallocated; default :data:`COLUMNS`) would need more than half of this machine's
    physical memory, naming ``name``, its value and the longest run that fits: the one
    rule for a run's length, in the library's loop and the co-simulation's. Where the
    memory size is not known (no ``os.sysconf``), nothing is refused here and numpy's
    allocation decides."""
    import os

    try:
        memory = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, ValueError, OSError):
        return
    row = columns * 8
    if (n_steps + 1) * row > memory // 2:
        longest = (memory // 2 // row - 1) * dt
        raise ParameterError(f"{name} = {stop_time!r} s needs a record of {n_steps + 1} steps "
                             f"({(n_steps + 1) * row / 2**30:.3g} GiB), more than half of this "
                             f"machine's memory: at most {longest:.6g} s fit")
