"""The holds freed by the loop: the retuned laws' errors on the motors, their holds and the longest hold
(scenario dynamic).

:mod:`.motors` takes each hold as R2's: the track stands still for R2's time tau while its command ramps through
zero at the path's own rate (M1).  In the loop the command does not keep the path's rate: the held track leaves
the robot behind and turns it, the law answers with a command that runs away from zero faster, and the PI
driver's current reaches static friction the other way sooner (H3, below; 0.16 to 0.38 s in the runs against R2's
0.49 s); released, the track is driven toward a command the law is already pulling back, and a fast enough law
(the retuned sliding mode) brings the command through zero a second time, so that the track comes to rest and is
held again.  None of that is in (M1).  Here the tracks are the plant's own equations (``rover_models.dynamics``, D1-D4)
with the static friction as events, driven by each law's continuous command::

    L di_j/dt = u_j - R i_j - k_m N w_j,   u_j = K_p (v_j* - r w_j) + K_i xi_j,   dxi_j/dt = v_j* - r w_j   (H1)
    [M] dw/dt = tau,  tau_j = eta N k_m i_j - c_v w_j - tau_c sgn(w_j)    (a moving track)
    w_j = 0, dw_j/dt = 0    while |f_j| <= tau_s, f_j = eta N k_m i_j - M_jk dw_k/dt   (a held track)    (H2)

with (v_L*, v_R*) = (v_c - b omega_c / 2, v_c + b omega_c / 2), (v_c, omega_c) the law's continuous command
(:func:`.laws.law_command`; the integral law's z5, z4) on the robot's errors (:func:`.laws.error_rates`) at the
tracks' own v = r (w_R + w_L)/2, omega = r (w_R - w_L)/(chi b) (S1).  These are :class:`.stick_slip.Loop`'s
equations, the one model :func:`.currents.loop_peak` solves too (with L/R -> 0, by RK4 at 1 ms, through the
first two reversals); here they are solved with the inductance, over the lap.  A moving track whose w_j reaches
0 is held (H2) unless f_j already exceeds tau_s; a held one is released, moving with the sign of f_j, when |f_j|
reaches tau_s: both are located as events of the ODE solver (LSODA, which takes the electrical time constant
L/R = 0.35 ms in its stride).  The driver never reaches the battery's limit on these paths (the benchmark's
voltage paragraph), so the clamp and its anti-windup are left out; :func:`hold_lap` raises when a voltage would
pass it.  The command is not clamped to +/- v_max either (the plant's driver clamps it; ``loop_peak`` does).

Why the loop frees the track sooner than R2 says
------------------------------------------------
Held, w_j = 0 and i_j = u_j / R (L/R is short), so the track is released when the driver's voltage has swung by
du = R (tau_c + tau_s) / (eta N k_m) from where it held the track against Coulomb friction (R2's argument); with
the command v_j*(t) the loop makes, from the hold's start t_0::

    K_p (v_j*(t_0 + tau) - v_j*(t_0)) + K_i integral_{t_0}^{t_0 + tau} v_j* dt = -/+ du                  (H3)

R2 is (H3) with v_j* = a (t - t_c), the path's own demand.  The held track leaves the robot behind and turns it,
and each law's answer adds to v_j* a term that grows with its error, the faster the law the more: so v_j* runs
away from zero faster than a (t - t_c) and (H3) is met sooner.  :func:`hold_lap` records the command at each
release beside the path's demand then: their ratio is how much faster.  Released, the track is driven the new
way while the law, its error turning, already pulls the command back; a fast enough law (the retuned sliding
mode) brings it back through zero, and the track comes to rest and is held again.

It is the release, not the hold's length, that (M1) misses: given the loop's own (shorter) hold lengths instead of
R2's, (M1) puts the PID's and the sliding mode's retuned-over-published ratios further from the runs' than R2's
do (``tests/test_mechanisms_retune.py``).  (M1) puts a freed track back on T_m(v_c) the instant it is freed; in
(H1, H2) it starts from rest toward a command already far from zero, with its driver's integrator wound up by the
hold (H3): the error it leaves after the release is what (M1) has no term for.

What is left out against the runs is the controller's and the plant's sampling (the command is held for h = 1 ms
in the runs, continuous here) and the plant's own event search (within a nanosecond): :func:`hold_lap` is the
loop in continuous time, not a co-simulation.  The holds a lap it counts are the times a track comes to rest and
stays there past a communication point (the benchmark counts a hold when a track's speed output is exactly 0 at
one); the longest hold is in those steps, as the benchmark measures it.
"""
import math

import numpy as np

from .stick_slip import Loop, sgn as _sgn

#: The ODE solver's longest step, s.
MAX_STEP = 0.02


def hold_lap(path, time_scale, law, gains, p, settle_time, step=1e-3, stop_time=None, tracks=False):
    """The loop of ``law`` with the tracks' motors, drivers and stick-slip (H1, H2), over a lap from the path's
    start (errors zero, each track in steady state at the path's first speed, as the runs start).

    Parameters
    ----------
    path, time_scale
        The path (a name or a trajectory) and its time scale.
    law : str
        "kanayama", "pid", "sliding_mode" (:func:`.laws.law_command`) or "integral" (the paper's law with
        tracking guidance, ``rover_models.control_law.controller_rates``).
    gains : dict
        The law's FMU parameters (for "integral": omega_n, zeta, tau, k_p, b).
    p : dict
        The plant's parameters (``rover_models.dynamics.DEFAULTS``).
    settle_time : float
        The RMS is over the samples t_j = j ``step`` >= settle_time.
    step : float
        The communication step the holds are counted at and the RMS is sampled at, s.
    stop_time : float, optional
        Default: one lap.
    tracks : bool
        Also return the tracks' speeds at the steps (``"tracks"``).

    Returns
    -------
    dict
        {"settled_rms_error_m", "max_error_m", "holds": holds a lap seen at the steps, "longest_hold_s": the
        longest, in steps times ``step``, "hold_list": [(t_start s, side "L"/"R", duration s, the track's command
        at the release m/s, the path's own demand of the track then m/s)] every hold (also those too short to be seen
        at a step; a hold the lap ends in has None for the last two)}; with ``tracks``, also "tracks": (t_j s,
        v_L,j, v_R,j m/s: r w of each track at the steps t_j = j ``step``).

    Raises
    ------
    RuntimeError
        When the ODE solver fails, or a driver's voltage would reach the battery's (then (H1) is not the driver).
    """
    from scipy.integrate import solve_ivp

    loop = Loop(path, time_scale, law, gains, p)
    trajectory = loop.trajectory
    stop = trajectory.period if stop_time is None else stop_time
    r = p["r"]
    L_, R_, kN = p["L"], p["R"], p["k_m"] * p["N"]
    tau_s = p["tau_s"]
    integral = loop.integral
    law0, tracks0, motion = loop.start()
    plant0 = [x for track in tracks0 for x in track]
    # law states at 0..4; plant states: i_L, w_L, xi_L, i_R, w_R, xi_R at 5.. 10

    def commands(t, s):
        """(v_L*, v_R*, law rates (5))."""
        return loop.commands(t, s[:5], *loop.speeds(s[6], s[9]))

    def torques(s, held):
        """(dw_L/dt, dw_R/dt), (f_L, f_R): eq. (D2)-(D4), the held sides' w fixed, f the holding torque."""
        tq = [loop.torque(s[5 + 3 * j], s[6 + 3 * j], motion[j]) for j in (0, 1)]
        return loop.accelerations((s[5], s[8]), tq, held)

    def make_rhs(held):
        def rhs(t, s):
            v_Lc, v_Rc, rates = commands(t, s)
            acc, _ = torques(s, held)
            out = rates
            for j, vc in enumerate((v_Lc, v_Rc)):
                i, w, xi = s[5 + 3 * j:8 + 3 * j]
                u = loop.voltage(vc, w, xi)
                out += [(u - R_ * i - kN * w) / L_, acc[j], vc - r * w]
            return out
        return rhs

    def make_events(held):
        """The events that end the mode, and the side each is of (None: the battery)."""
        events, sides = [], []
        for j in (0, 1):
            if held[j]:
                for sign in (1.0, -1.0):
                    def release(t, s, j=j, sign=sign):
                        return sign * torques(s, held)[1][j] - tau_s
                    release.terminal, release.direction = True, 1.0
                    events.append(release)
                    sides.append(j)
            else:
                def rest(t, s, j=j, m=motion[j]):
                    return m * s[6 + 3 * j]
                rest.terminal, rest.direction = True, -1.0
                events.append(rest)
                sides.append(j)

        def battery(t, s):
            v_Lc, v_Rc, _ = commands(t, s)
            return max(abs(loop.voltage(vc, s[6 + 3 * j], s[7 + 3 * j])) for j, vc in
                       enumerate((v_Lc, v_Rc))) - p["V_bat"]
        battery.terminal, battery.direction = True, 1.0
        events.append(battery)
        sides.append(None)
        return events, sides

    samples = np.arange(0, round(stop / step) + 1) * step
    state = np.array(law0 + plant0, dtype=float)
    held = [False, False]
    t = 0.0
    rows, times = [], []
    holds, started = [], [None, None]
    while t < samples[-1] - 1e-12:
        ev, sides = make_events(held)
        t_eval = samples[(samples > t + 1e-12) | ((samples == 0.0) & (t == 0.0))]
        sol = solve_ivp(make_rhs(tuple(held)), (t, samples[-1]), state, method="LSODA", max_step=MAX_STEP,
                        rtol=1e-8, atol=1e-12, t_eval=t_eval, events=ev)
        if sol.status == -1:
            raise RuntimeError(f"path {getattr(path, 'name', path)}, {law}: the stick-slip loop did not solve: "
                               f"{sol.message}")
        rows.append(sol.y)
        times.append(sol.t)
        if sol.status != 1:
            break
        k = next(n for n, e in enumerate(sol.t_events) if len(e))
        t = float(sol.t_events[k][0])
        state = np.array(sol.y_events[k][0], dtype=float)
        j = sides[k]
        if j is None:
            raise RuntimeError(f"path {getattr(path, 'name', path)}, {law}: a driver's voltage reaches the battery's "
                               f"{p['V_bat']} V at t = {t:.3f} s: (H1) leaves the clamp out")
        if held[j]:
            motion[j] = _sgn(float(torques(state, held)[1][j]))      # the way the holding torque pushes it
            held[j] = False
            holds.append((started[j], "LR"[j], t - started[j], commands(t, state)[j], loop.demand(t, j)))
        else:
            state[6 + 3 * j] = 0.0
            held[j] = True
            motion[j] = 0
            started[j] = t
            _, f = torques(state, held)
            if abs(float(f[j])) > tau_s:       # static friction cannot hold it: it turns on at once
                held[j] = False
                motion[j] = _sgn(float(f[j]))
                holds.append((t, "LR"[j], 0.0, commands(t, state)[j], loop.demand(t, j)))
    for j in (0, 1):
        if held[j]:
            holds.append((started[j], "LR"[j], samples[-1] - started[j], None, None))
    t_all = np.concatenate(times)
    y = np.concatenate(rows, axis=1)
    if integral:
        ref = np.array([trajectory.pose(tt)[:2] for tt in t_all])
        e = np.hypot(y[0] - ref[:, 0], y[1] - ref[:, 1])
    else:
        e = np.hypot(y[0], y[1])
    keep = t_all >= settle_time - 1e-9
    seen = []
    for t0, _, d, _, _ in sorted(holds):
        # the steps j h inside [t0, t0 + d]: the benchmark sees the track at rest at those
        first, last = math.ceil(t0 / step - 1e-9), math.floor((t0 + d) / step + 1e-9)
        if last >= first and last >= 1:
            seen.append(last - max(first, 1) + 1)
    found = {"settled_rms_error_m": float(np.sqrt(np.mean(e[keep] ** 2))) if keep.any() else None,
             "max_error_m": float(e.max()), "holds": len(seen), "longest_hold_s": max(seen, default=0) * step,
             "hold_list": [(float(a), s_, float(d), None if c is None else float(c), None if q is None else float(q))
                           for a, s_, d, c, q in sorted(holds)]}
    if tracks:
        found["tracks"] = (t_all, r * y[6], r * y[9])
    return found

