"""Desired trajectories I-III, eq. (22)-(24), with analytic derivatives and time scaling.

Read as in PAPER_NOTES.md (the OCR's "pi i/2" is pi/2), in the paper's time tau::

    I:   x_d = 2 sin(2 pi tau),          y_d = 2 sin(2 pi tau + pi/2)   circle r = 2 m, period 1
    II:  x_d = 2 sin(pi tau + pi/2),     y_d = 2 sin(2 pi tau + pi/4)   Lissajous, period 2
    III: x_d = 2 sin(2 pi tau + pi/4),   y_d = 2 sin(pi tau + pi/2)     Lissajous, period 2

Time scale ``s``: p_d(t) = P(t / s).  s = 1 is the paper as printed; s > 1 slows
the path down, so velocities scale by 1/s and accelerations by 1/s^2.

Plain floats and the ``math`` module only: this file is bundled into every FMU.
"""
import math

from .kinematics import wheel_speeds

_PI = math.pi

#: Each path: ((amplitude, angular rate, phase) for x, (...) for y, period), paper time.
PATHS = {
    "I": ((2.0, 2.0 * _PI, 0.0), (2.0, 2.0 * _PI, _PI / 2.0), 1.0),
    "II": ((2.0, _PI, _PI / 2.0), (2.0, 2.0 * _PI, _PI / 4.0), 2.0),
    "III": ((2.0, 2.0 * _PI, _PI / 4.0), (2.0, _PI, _PI / 2.0), 2.0),
}

#: Integer codes, for FMU parameters (FMI 2.0 has no string-valued tunable enums here).
PATH_CODES = {1: "I", 2: "II", 3: "III"}
PATH_NAMES = {name: code for code, name in PATH_CODES.items()}

#: Fraction of v_max that ``auto_time_scale`` allows the fastest wheel.
FEASIBILITY_MARGIN = 0.9
#: ``auto_time_scale`` rounds s up to a multiple of this, so that a period is a
#: whole number of milliseconds.
TIME_SCALE_QUANTUM = 1e-3


class Trajectory:
    """Path ``name`` at time scale ``s``: p_d(t) = P(t/s) and its derivatives.

    Parameters
    ----------
    name : {"I", "II", "III"}
    time_scale : float
        s > 0.  1 is the paper as printed.
    """

    def __init__(self, name, time_scale=1.0):
        if name not in PATHS:
            raise ValueError(f"path must be one of {', '.join(PATHS)}, got {name!r}")
        if not (time_scale > 0.0 and math.isfinite(time_scale)):
            raise ValueError(f"time scale must be a finite number > 0, got {time_scale!r}")
        (ax, wx, px), (ay, wy, py), period = PATHS[name]
        s = float(time_scale)
        self.name = name
        self.time_scale = s
        #: One period of the scaled path, s.
        self.period = period * s
        # Rates in real time: sin(w tau + phi) = sin((w/s) t + phi).
        self._x = (ax, wx / s, px)
        self._y = (ay, wy / s, py)

    def evaluate(self, t):
        """Return (x_d, y_d, xdot_d, ydot_d, xddot_d, yddot_d) at time t (m, m/s, m/s^2)."""
        ax, wx, px = self._x
        ay, wy, py = self._y
        argx = wx * t + px
        argy = wy * t + py
        sx, cx = math.sin(argx), math.cos(argx)
        sy, cy = math.sin(argy), math.cos(argy)
        return (ax * sx, ay * sy,
                ax * wx * cx, ay * wy * cy,
                -ax * wx * wx * sx, -ay * wy * wy * sy)

    def pose(self, t):
        """Return (x_d, y_d, heading along the tangent) at time t."""
        x, y, xd, yd, _, _ = self.evaluate(t)
        return x, y, math.atan2(yd, xd)

    def body_velocity(self, t):
        """Speed and turn rate the path demands at t: (v, omega) = (|p'|, (x'y'' - y'x'')/|p'|^2)."""
        _, _, xd, yd, xdd, ydd = self.evaluate(t)
        v2 = xd * xd + yd * yd
        if v2 == 0.0:
            return 0.0, 0.0
        return math.sqrt(v2), (xd * ydd - yd * xdd) / v2

    def wheel_demand(self, t, b):
        """Largest |wheel speed| needed to follow the path exactly at t: v + b|omega|/2."""
        v, omega = self.body_velocity(t)
        return v + 0.5 * b * abs(omega)


def peak_wheel_demand(name, b, time_scale=1.0, samples=4000):
    """Largest wheel speed needed over one period, and the paper time where it occurs.

    A grid of ``samples`` points finds the peak; golden-section search on the
    neighbouring interval refines it to ~1e-12 relative.

    Returns
    -------
    (peak, tau_at_peak) : (m/s at this time scale, paper time in [0, period))
    """
    unit = Trajectory(name, 1.0)
    period = unit.period
    grid = [period * i / samples for i in range(samples)]
    values = [unit.wheel_demand(tau, b) for tau in grid]
    i_best = max(range(samples), key=values.__getitem__)
    lo, hi = grid[i_best] - period / samples, grid[i_best] + period / samples
    ratio = (math.sqrt(5.0) - 1.0) / 2.0
    for _ in range(80):
        m1 = hi - ratio * (hi - lo)
        m2 = lo + ratio * (hi - lo)
        if unit.wheel_demand(m1, b) > unit.wheel_demand(m2, b):
            hi = m2
        else:
            lo = m1
    tau = 0.5 * (lo + hi)
    peak = max(unit.wheel_demand(tau, b), values[i_best])
    return peak / time_scale, tau % period


def auto_time_scale(name, b, v_max, margin=FEASIBILITY_MARGIN):
    """Smallest s (rounded up to ``TIME_SCALE_QUANTUM``, and at least that) keeping both wheels within margin*v_max.

    Wheel speeds scale as 1/s, so s = peak(s=1) / (margin * v_max), rounded up;
    inf when that is not a finite number.
    """
    peak, _ = peak_wheel_demand(name, b)
    exact = peak / (margin * v_max)
    if not math.isfinite(exact / TIME_SCALE_QUANTUM):   # no finite time scale is slow enough
        return math.inf
    return max(TIME_SCALE_QUANTUM, round(math.ceil(exact / TIME_SCALE_QUANTUM - 1e-9) * TIME_SCALE_QUANTUM, 9))


def reference_start(trajectory, b, t=0.0):
    """Pose and wheel speeds that put the robot exactly on the path at t.

    Returns
    -------
    dict with x0, y0, theta0 (heading along the tangent) and v_L0, v_R0 = v -/+ b omega/2.
    """
    x, y, theta = trajectory.pose(t)
    v_L, v_R = wheel_speeds(*trajectory.body_velocity(t), b)
    return {"x0": x, "y0": y, "theta0": theta, "v_L0": v_L, "v_R0": v_R}
