"""A law's loop with the tracks' motors, PI drivers and stick-slip: the one model that
:func:`.retune_holds.hold_lap` (over a lap) and :func:`.currents.loop_peak` (through the lap's first two
reversals) solve (scenario dynamic).

The law's continuous command (:func:`.laws.law_command` on the robot-frame errors, or the integral law's
z5, z4 in the world frame) drives both tracks' PI drivers and motors, and the tracks drive the robot.  The
tracks are the plant's own equations (``rover_models.dynamics``, D1-D4 and S1), with static friction as the
plant makes it (numbered as :mod:`.retune_holds`, which the report cites, numbers them)::

    L di_j/dt = u_j - R i_j - k_m N w_j,   u_j = K_p (v_j* - r w_j) + K_i xi_j,   dxi_j/dt = v_j* - r w_j   (H1)
    [M] dw/dt = tau,  tau_j = K i_j - c_v w_j - tau_c sgn(w_j)    (a moving track)
    w_j = 0, dw_j/dt = 0    while |f_j| <= tau_s, f_j = K i_j - M_jk dw_k/dt   (a held track)            (H2)
    v = r (w_R + w_L) / 2,   omega = r (w_R - w_L) / (chi b)                                           (S1)

with K = eta N k_m the sprocket's torque per ampere, [M] the plant's mass matrix (D4, taken from
``rover_models.dynamics.DriveModel``, so that there is one), (v_L*, v_R*) = (v_c - b omega_c / 2,
v_c + b omega_c / 2) a robot-frame law's command split by the track width b (the integral law's are its
z5, z4), and the robot's errors (:func:`.laws.error_rates`) or pose driven by (S1).  A held track's w_j stays 0 and the other's
acceleration is tau_k / [M]_kk; with both moving, dw/dt = [M]^-1 tau.  A moving track whose w_j reaches 0
is held; a held one is released, moving the way f_j pushes it, when |f_j| passes tau_s.

:class:`Loop` holds these equations (the law, the drivers, the torques and accelerations); the two
entry points differ only in how they solve them, which moves a hold's edges by up to a step of
loop_peak's (seen: 0.5 ms on path II, ``tests/test_mechanisms_stick_slip.py``):

- :func:`.retune_holds.hold_lap` keeps the inductance (L/R = 0.35 ms) and locates the holds and releases
  as events of an ODE solver (LSODA), the command unclamped (it raises when a driver's voltage would
  reach the battery's);
- :func:`.currents.loop_peak` takes L/R -> 0 (i_j = (u_j - k_m N w_j) / R), steps classical RK4 at 1 ms
  checking the holds at the steps, and clamps the command to +/- v_max as the plant's driver does.

Both start as the runs do: errors zero (the integral law at the path's first pose, z4, z5 at its first
track speeds), each track in steady state at the path's first speed (``rover_models.dynamics.steady_state``:
its current carrying the friction, its integrator at that voltage).
"""
import math

from rover_models import dynamics
from rover_models.kinematics import saturate

from .laws import error_rates, law_command, reference, trajectory_of


def mass_matrix(p):
    """[M] of eq. (D4), kg m^2 at the sprocket: the plant's own (``rover_models.dynamics.DriveModel``'s),
    ((a + c + J_d, a - c), (a - c, a + c + J_d)), a = m r^2 / 4, c = J r^2 / (chi b)^2, J_d = eta N^2 J_m."""
    return dynamics.DriveModel(p).M


class Loop:
    """The equations (H1, H2, S1) of ``law`` on ``path`` with the plant's parameters ``p``.

    Parameters
    ----------
    path, time_scale
        The path (a name or a trajectory) and its time scale.
    law : {"kanayama", "pid", "sliding_mode", "integral"}
        The robot-frame laws of :func:`.laws.law_command`, or the paper's law with tracking guidance
        (``rover_models.control_law.controller_rates``, the corrected law).
    gains : dict
        The law's FMU parameters (for "integral": omega_n, zeta, tau, k_p, b).
    p : dict
        The plant's parameters (``rover_models.dynamics.DEFAULTS``).
    b : float, optional
        The track width that splits the law's command and the path's first speeds into the tracks' (default:
        the plant's ``p["b"]``; :func:`.currents.loop_peak` gives the integral law its own ``gains["b"]``, the
        same 0.277 m in every benchmark case).

    Attributes
    ----------
    trajectory
        The path as :func:`.laws.trajectory_of` gives it.
    M : ((float, float), (float, float))
        [M] of (D4), kg m^2 at the sprocket.
    K : float
        eta N k_m, N m/A.
    """

    def __init__(self, path, time_scale, law, gains, p, b=None):
        self.trajectory = trajectory_of(path, time_scale)
        self.law, self.gains, self.p = law, gains, p
        self.integral = law == "integral"
        self.b = p["b"] if b is None else b
        self.width = p["chi"] * p["b"]                       # (S1): the effective track width
        self.M = mass_matrix(p)
        self.K = p["eta"] * p["N"] * p["k_m"]
        if self.integral:
            from rover_models import control_law

            self._control_law = control_law

    def start(self):
        """The start: (the law's five states, ((i_L, w_L, xi_L), (i_R, w_R, xi_R)), [sgn w_L, sgn w_R]).

        The law's states are (e_x, e_y, e_theta, i_1, i_2), zero, or the integral law's (x, y, theta, z4, z5)
        at the path's first pose and track speeds; each track turns steadily at the path's first speed.
        """
        p, b = self.p, self.b
        v0, w0 = reference(self.trajectory, 0.0)
        speeds = (v0 - 0.5 * b * w0, v0 + 0.5 * b * w0)
        if self.integral:
            x0, y0, th0 = self.trajectory.pose(0.0)
            law0 = [x0, y0, th0, speeds[1], speeds[0]]
        else:
            law0 = [0.0] * 5
        tracks, motion = [], []
        for v_j in speeds:
            w = v_j / p["r"]
            i, u = dynamics.steady_state(p, w)
            tracks.append((i, w, u / p["K_i"]))
            motion.append(sgn(w))
        return law0, tuple(tracks), motion

    def speeds(self, w_L, w_R):
        """(v, omega) of the robot on tracks turning at (w_L, w_R), eq. (S1)."""
        r = self.p["r"]
        return 0.5 * r * (w_R + w_L), r * (w_R - w_L) / self.width

    def commands(self, t, s, v, omega):
        """(v_L*, v_R*, the five rates of the law's states ``s``) at t, the robot moving at (v, omega)."""
        if self.integral:
            g, cl = self.gains, self._control_law
            x, y, th, z4, z5 = s
            x_d, y_d, xd, yd, xdd, ydd = self.trajectory.evaluate(t)
            u1, u2, _, _ = cl.controller_rates(
                z4, z5, x, y, th, x_d, y_d, xd, yd, xdd, ydd, cl.GUIDANCE_TRACKING, cl.LAW_CORRECTED,
                g["omega_n"], g["zeta"], g["tau"], 0.0, g["k_p"], g["b"], self.p["v_max"])
            return z5, z4, [v * math.cos(th), v * math.sin(th), omega, u1, u2]
        e_x, e_y, e_t, i_1, i_2 = s
        v_r, w_r = reference(self.trajectory, t)
        v_c, w_c, d_1, d_2 = law_command(self.law, self.gains, e_x, e_y, e_t, i_1, i_2, v_r, w_r)
        b = self.b
        return v_c - 0.5 * b * w_c, v_c + 0.5 * b * w_c, [*error_rates(v, omega, e_x, e_y, e_t, v_r, w_r), d_1, d_2]

    def clamped(self, command):
        """The command as the plant's driver takes it: clamped to +/- v_max."""
        return saturate(command, self.p["v_max"])

    def voltage(self, command, w, xi):
        """u_j of the PI driver (H1), V, inside the battery's limit."""
        p = self.p
        return p["K_p"] * (command - p["r"] * w) + p["K_i"] * xi

    def torque(self, i, w, motion):
        """tau_j of (D2), N m: the drive torque less friction, Coulomb's the way the track moves (none held)."""
        p = self.p
        return self.K * i - p["c_v"] * w - p["tau_c"] * motion

    def accelerations(self, currents, torques, held):
        """((dw_L/dt, dw_R/dt), (f_L, f_R)): (D3) with the held sides' w fixed (H2), and the torque f_j static
        friction must supply to hold side j, K i_j - M_jk dw_k/dt."""
        (m11, m12), (m21, m22) = self.M
        if held[0] and held[1]:
            acc = [0.0, 0.0]
        elif held[0]:
            acc = [0.0, torques[1] / m22]
        elif held[1]:
            acc = [torques[0] / m11, 0.0]
        else:
            det = m11 * m22 - m12 * m21
            acc = [(m22 * torques[0] - m12 * torques[1]) / det, (-m21 * torques[0] + m11 * torques[1]) / det]
        return acc, [self.K * currents[0] - m12 * acc[1], self.K * currents[1] - m21 * acc[0]]

    def demand(self, t, j):
        """The path's own demand of track j (0: L, 1: R) at t, m/s."""
        v_r, w_r = reference(self.trajectory, t)
        return v_r + (0.5 if j else -0.5) * self.p["b"] * w_r


def sgn(x):
    """-1, 0 or 1: the sign of ``x``, an int."""
    return int(x > 0.0) - int(x < 0.0)
