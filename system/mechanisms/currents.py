"""The motors' peak current: friction at any speed, and the breakaway after a hold (scenario dynamic).

The plant's equations are ``rover_models.dynamics`` (D1)-(D4), its parameters
:func:`rover_models.dynamics.derive`'s; K = eta N k_m is the torque per ampere at the sprocket.

Running.  A track that moves steadily (w' = 0, D2 and D3) needs the current that carries its
friction::

    i_run(w) = (tau_c + c_v |w|) / K                                                       (C1)

With c_v = 0 (``derive``: no data separates viscous from Coulomb friction) that is the same at every
speed, the paths' top speed too: tau_c / K = I_stall tau_c / T_stall = 1.000 A.  Speeding up adds
J w' / K (J the track's inertia, below); on path I, a circle run at constant speed, nothing does.

Breakaway.  Held at rest, a track turns again when its motor's torque exceeds static friction
(the share the other side's acceleration takes through [M] aside)::

    i_b = tau_s / K                                                                        (C2)

1.000 A as well (tau_s = tau_c: no Stribeck drop assumed).  At that instant the track is at rest
and its command v_c is already v_b beyond zero: the PI driver has been ramping the voltage through
the hold (eq. R2 of ``rover_cosim.rover5``) and still sees the speed error v_b.  From there the
track is moving, its Coulomb torque constant, and the side's equations are linear (D1-D3, one side,
its own inertia J = [M]_jj = J_d + m r^2/4 + J_chassis r^2/(chi b)^2, eq. D4)::

    L i' = u - R i - k_m N w,    J w' = K i - tau_c,    xi' = v_c - r w,
    u = K_p (v_c - r w) + K_i xi,    v_c = v_b + a t                                        (C3)

from i = i_b, w = 0 and the integrator where u = R i_b.  In its departure from that state the
system is homogeneous in (v_b, a), so the current's excess over i_b is v_b g_1(t) + a g_2(t): the
track accelerates to catch its command, and the current peaks some 20 ms after the breakaway
(:func:`breakaway_peak`) at::

    i_peak = i_b + max_t (v_b g_1(t) + a g_2(t))                                            (C4)

The hold sets (v_b, a).  At the path's own rate of command a (R2's hold tau, v_b = a tau) every
controller would peak alike (:func:`peak_at_path_rate`).  In the loop the controller pushes the
held track's command on, so the hold is shorter and v_b larger.  Held (w = 0, L/R aside) the
driver's voltage swing over the hold is du = K_p v_b + K_i int v_c dt = R (tau_c + tau_s) / K; a
command at a constant rate a held for a measured tau has (R2 inverted, :func:`hold_ramp`)::

    a = du / (K_i tau^2 / 2 + K_p tau),   v_b = a tau                                       (C5)

and a command whose rate grows through the hold (as the loop's does) has int v_c dt <= v_b tau / 2,
so v_b >= du / (K_p + K_i tau / 2), the ramp's: (C4) with (C5), :func:`peak_after_hold`, is then a
lower bound of the peak, from the run's hold.
"""
import numpy as np

#: The grid (s) on which (C3) is stepped, and how long after the breakaway (s) the peak is looked for.
STEP_S = 1.0e-4
WINDOW_S = 0.3


def torque_per_amp(p):
    """K = eta N k_m, N m/A: the sprocket's torque per ampere."""
    return p["eta"] * p["N"] * p["k_m"]


def running_current(p, speed):
    """i_run (A) of a track moving steadily at ``speed`` (m/s), eq. (C1)."""
    return (p["tau_c"] + p["c_v"] * abs(speed) / p["r"]) / torque_per_amp(p)


def breakaway_current(p):
    """i_b (A), eq. (C2): the current at which a held track turns again."""
    return p["tau_s"] / torque_per_amp(p)


def track_inertia(p):
    """[M]_jj (kg m^2, at the sprocket): one track's own inertia in (D4), J_d + m r^2/4 + J r^2/(chi b)^2."""
    r = p["r"]
    return p["eta"] * p["N"] ** 2 * p["J_m"] + p["m"] * r * r / 4.0 + p["J"] * r * r / (p["chi"] * p["b"]) ** 2


def breakaway_peak(p, v_b, a, window=WINDOW_S, step=STEP_S):
    """(i_peak A, its time after the breakaway s): eq. (C3)-(C4) from a breakaway with the command at ``v_b``
    (m/s, beyond zero in the direction the track turns) and rising at ``a`` (m/s^2).

    (C3) is linear in x = (i, w, xi, v_c, a, 1), x' = A x, stepped exactly by expm(A ``step``) over ``window``.
    """
    from scipy.linalg import expm

    K, R, L, r, kN = torque_per_amp(p), p["R"], p["L"], p["r"], p["k_m"] * p["N"]
    K_p, K_i, J = p["K_p"], p["K_i"], track_inertia(p)
    i_b = breakaway_current(p)
    A = np.zeros((6, 6))
    # L i' = K_p (v_c - r w) + K_i xi - R i - kN w
    A[0] = [-R / L, -(K_p * r + kN) / L, K_i / L, K_p / L, 0.0, 0.0]
    A[1] = [K / J, 0.0, 0.0, 0.0, 0.0, -p["tau_c"] / J]          # J w' = K i - tau_c
    A[2] = [0.0, -r, 0.0, 1.0, 0.0, 0.0]                           # xi' = v_c - r w
    A[3, 4] = 1.0                                                  # v_c' = a
    x = np.array([i_b, 0.0, (R * i_b - K_p * v_b) / K_i, v_b, a, 1.0])
    phi = expm(A * step)
    best, at = i_b, 0.0
    for k in range(1, round(window / step) + 1):
        x = phi @ x
        if x[0] > best:
            best, at = float(x[0]), k * step
    return best, at


def voltage_swing(p):
    """du = R (tau_c + tau_s) / K, V: how far the held track's driver must move its voltage (eq. R2)."""
    return p["R"] * (p["tau_c"] + p["tau_s"]) / torque_per_amp(p)


def hold_ramp(p, hold):
    """a (m/s^2), eq. (C5): the constant rate of command whose hold (R2) lasts ``hold`` s."""
    return voltage_swing(p) / (0.5 * p["K_i"] * hold * hold + p["K_p"] * hold)


def peak_after_hold(p, hold):
    """i_peak (A) after a hold of ``hold`` s of a command at a constant rate, (C4) with (C5): a lower bound of the
    peak when the command's rate grows through the hold (module docstring)."""
    a = hold_ramp(p, hold)
    return breakaway_peak(p, a * hold, a)[0]


def peak_at_path_rate(p, a):
    """i_peak (A) after R2's hold at the path's own rate of command ``a`` (m/s^2): (C4) with v_b = |a| tau."""
    from ..rover5 import stick_time

    tau = stick_time(p, a)
    return breakaway_peak(p, abs(a) * tau, abs(a))[0]


def acceleration_current(p, accel):
    """J accel / (r K), A: what accelerating a track at ``accel`` (m/s^2) adds to (C1)."""
    return track_inertia(p) * abs(accel) / (p["r"] * torque_per_amp(p))

