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

The loop.  What the controller does to the held track's command is its law's answer to the hold,
so :func:`loop_peak` solves the law and the tracks together, the law's continuous command (no
sample-and-hold) driving both tracks' PI drivers and motors (D1-D4 with L/R -> 0: i = (u - k_m N w)/R,
0.35 ms against the loop's 20 ms and slower), from the reference start through the lap's first two
reversals and a second beyond: :class:`.stick_slip.Loop`'s equations, the one model
:func:`.retune_holds.hold_lap` solves over the lap with the inductance and the holds as ODE events.
A track that comes to rest is held (w = 0) while the torque that holds it, K i_j - [M]_jk w_k', is
within tau_s, as the plant does, and the other side's acceleration is then tau_k / [M]_kk.  The laws are Kanayama, the PID and sliding mode in the robot frame
(:func:`.laws.law_command`, :func:`.laws.error_rates`) and the integral controller in the world frame
(``rover_models.control_law.controller_rates``, tracking guidance, corrected law: z4 = v_R, z5 = v_L
are its commands).  Classical RK4 at :data:`LOOP_STEP_S`.  Paths II and III reverse a track twice in
their first half and mirror that in the second (the same reversals half a lap later on the other
track), so the holds of the first half, twice over, stand for the lap's.
"""
import math

import numpy as np

#: The grid (s) on which (C3) is stepped, and how long after the breakaway (s) the peak is looked for.
STEP_S = 1.0e-4
WINDOW_S = 0.3
#: :func:`loop_peak`'s RK4 step (s), and how long after the lap's second reversal (s) it runs.
LOOP_STEP_S = 1.0e-3
AFTER_S = 1.0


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
    from .stick_slip import mass_matrix

    return mass_matrix(p)[0][0]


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



def loop_peak(path, time_scale, law, gains, p, step=LOOP_STEP_S, after=AFTER_S):
    """The peak motor current (A) of ``law`` on the motors through the lap's first two track reversals, with the
    holds as the plant makes them (module docstring, "The loop").

    Parameters
    ----------
    path, time_scale
        The path (a name or a trajectory) and its time scale.
    law : {"kanayama", "pid", "sliding_mode", "integral"}
    gains : dict
        The law's FMU parameters (for "integral": omega_n, zeta, tau, k_p, b).
    p : dict
        The plant's parameters (``rover_models.dynamics.DEFAULTS``).

    Returns
    -------
    dict or None
        {"peak_A", "peak_at_s", "holds_s": each hold's length, in order, "holds": [{"side", "start_s",
        "length_s"}] the same holds, "stop_s": the window's end}; None on a path that never reverses a track.
    """
    from ..rover5 import track_reversals
    from .stick_slip import Loop, sgn

    b_c = gains.get("b", p["b"]) if law == "integral" else p["b"]
    loop = Loop(path, time_scale, law, gains, p, b=b_c)
    reversals = sorted(t for t, _, _ in track_reversals(loop.trajectory, p["b"]))
    if not reversals:
        return None
    n = math.ceil((reversals[min(1, len(reversals) - 1)] + after) / step - 1e-9)
    stop = round(n * step, 9)                                  # a whole number of steps
    R, r, kN, tau_s = p["R"], p["r"], p["k_m"] * p["N"], p["tau_s"]
    first, ((_, w_L, xi_L), (_, w_R, xi_R)), motion = loop.start()
    xi = (xi_L, xi_R)

    def rates(t, state, held):
        """(state', (i_L, i_R), (f_L, f_R): the torque static friction must supply to a held side)."""
        s, (wl, wr, xl, xr) = state[:5], state[5:]
        v, omega = loop.speeds(wl, wr)
        c_L, c_R, ds = loop.commands(t, s, v, omega)
        c_L, c_R = loop.clamped(c_L), loop.clamped(c_R)
        i_L = (loop.voltage(c_L, wl, xl) - kN * wl) / R
        i_R = (loop.voltage(c_R, wr, xr) - kN * wr) / R
        (a_L, a_R), holding = loop.accelerations(
            (i_L, i_R), (loop.torque(i_L, wl, motion[0]), loop.torque(i_R, wr, motion[1])), held)
        return np.array([*ds, a_L, a_R, c_L - r * wl, c_R - r * wr]), (i_L, i_R), holding

    state = np.array([*first, w_L, w_R, *xi], dtype=float)
    held, since, holds, starts = [False, False], [0.0, 0.0], [], []
    peak, peak_at = 0.0, 0.0
    for k in range(n + 1):
        t = k * step
        k1, amps, holding = rates(t, state, held)
        released = False
        for j in (0, 1):
            if abs(amps[j]) > peak:
                peak, peak_at = abs(amps[j]), t
            if held[j] and abs(holding[j]) > tau_s:          # static friction lets go
                held[j], motion[j], released = False, sgn(holding[j]), True
                holds.append(t - since[j])
                starts.append(("LR"[j], since[j]))
        if k == n:
            break
        if released:
            k1 = rates(t, state, held)[0]
        k2 = rates(t + 0.5 * step, state + 0.5 * step * k1, held)[0]
        k3 = rates(t + 0.5 * step, state + 0.5 * step * k2, held)[0]
        k4 = rates(t + step, state + step * k3, held)[0]
        new = state + (step / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        for j in (0, 1):
            if not held[j] and motion[j] * new[5 + j] <= 0.0:     # came to rest: held from here
                new[5 + j], held[j], motion[j], since[j] = 0.0, True, 0, t + step
        state = new
    return {"peak_A": peak, "peak_at_s": peak_at, "holds_s": holds, "stop_s": stop,
            "holds": [{"side": side, "start_s": t0, "length_s": d} for (side, t0), d in zip(starts, holds)]}

