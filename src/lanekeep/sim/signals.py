"""The signal names of a closed-loop record, one column each (in-process and FMU runs alike).

Kept apart from :mod:`lanekeep.sim.loop` so that the co-simulation master and a sweep
worker name their columns without importing the in-process library (scipy).
"""

COLUMNS = ("time", "s", "curvature", "true_e_y", "true_e_phi", "vx", "yaw_rate", "vy", "X", "Y",
           "psi", "a_y", "delta", "steering_wheel_angle", "delta_star", "delta_feedback",
           "delta_feedforward", "delta_bar", "h", "barrier_active", "saturated", "status",
           "e_y", "de_y", "e_phi", "de_phi")
