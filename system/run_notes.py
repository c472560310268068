"""What `rover-cosim run` says beside its numbers: its summary (of a case, or of an SSP system), and the notes.

A note is one line on stderr for a run whose result would otherwise be
silently bad: a path the wheels cannot follow at this time scale, a step too
coarse for the controller's bandwidth, wheels at their limit most of the run,
a ``--guidance`` that reaches no parameter.  Each function here returns the
text (a note: None when there is nothing to say); the command line prints it.
The texts are the format strings below, filled with the run's numbers.
"""
import math
from pathlib import Path

#: A note names a run whose wheels sat at their limit on more than this share of the steps.
SATURATED_MOST = 0.5

METRICS_ERROR = ("tracking error    max {max_error}   RMS {rms_error}   (max |z1| {max_abs_z1}, "
                 "max |z2| {max_abs_z2})")
METRICS_WHEELS = {
    "plant": "wheel speed       max |v| {max_wheel:.5f} m/s  (limit {v_max:g} m/s), saturated {percent:.1f} % of the "
             "time",
    "commands": "wheel command     max |v_cmd| {max_wheel:.5f} m/s  (limit {v_max:g} m/s), at or beyond the limit "
                "{percent:.1f} % of the time (the plant reports no v_L, v_R)",
    None: "wheel speed       not measured: the plant reports no v_L, v_R and the controller no v_L_cmd, v_R_cmd",
}

INFEASIBLE_TIME_SCALE = ("note: at time scale {time_scale:g}, path {path} needs wheel speeds up to {demand:.3g} m/s, "
                         "{ratio:.1f} x the limit of {v_max:g} m/s; the wheels will saturate (--time-scale auto gives "
                         "{auto:g}). Running anyway.")
SATURATED = "note: a wheel was at its limit of {v_max:g} m/s on {percent:.1f} % of the steps"
SATURATED_INFEASIBLE = (": the path asks for more than the robot can do at this time scale, so the tracking error "
                        "measures the limit, not the controller (--time-scale auto slows the path until it fits)")
SATURATED_BY_CONTROLLER = (", although following the path needs at most {demand:.3g} m/s: the controller drove the "
                           "wheels there itself (lost the path, or the loop is unstable at h = {step:g} s)")
COARSE_STEP = ("note: h = {step:g} s is too coarse for the controller: omega_n h = {omega_n_h:.3g} (omega_n = "
               "{omega_n:g} rad/s), at or above {bound:.3g}, the stability bound of its sampled steering loop at "
               "zeta = {zeta:g}; the heading will oscillate and the error grow (a step below {max_step:.3g} s, or a "
               "smaller controller.omega_n, keeps it stable). Running anyway.")
UNUSED_GUIDANCE = "note: --guidance {guidance} has no effect: {fmu} has no parameter guidance"


def fmt(x, unit=""):
    """A metric in the summary: 4 significant digits in scientific notation, or "nan"."""
    return f"{x:.3e}{unit}" if math.isfinite(x) else "nan"


def metrics_lines(m):
    """The summary's lines on the tracking error and the wheels, from a run's metrics ``m``."""
    wheels = getattr(m, "wheel_speeds", "plant")
    if wheels in ("plant", "commands"):
        wheel_line = METRICS_WHEELS[wheels].format(max_wheel=m.max_wheel, v_max=m.v_max,
                                                   percent=100 * m.saturated_fraction)
    else:
        wheel_line = METRICS_WHEELS[None]
    return [METRICS_ERROR.format(max_error=fmt(m.max_error, " m"), rms_error=fmt(m.rms_error, " m"),
                                 max_abs_z1=fmt(m.max_abs_z1, " m"), max_abs_z2=fmt(m.max_abs_z2, " m")),
            wheel_line]


def note_infeasible_time_scale(case):
    """A path that needs wheel speeds beyond the limit at this time scale: the wheels will saturate (before the run)."""
    limit = case.parameters["plant"]["v_max"]
    if not case.peak_wheel_demand > limit:
        return None
    return INFEASIBLE_TIME_SCALE.format(time_scale=case.time_scale, path=case.config.path,
                                        demand=case.peak_wheel_demand, ratio=case.peak_wheel_demand / limit,
                                        v_max=limit, auto=case.auto_time_scale)


def note_saturation(case, metrics):
    """A run whose wheels sat at the limit most of the time measured the limit, not tracking: say so, and why."""
    share = metrics.saturated_fraction
    if not metrics.samples or not share > SATURATED_MOST:
        return None
    said = SATURATED.format(v_max=metrics.v_max, percent=100 * share)
    if case.peak_wheel_demand > metrics.v_max:
        return said + SATURATED_INFEASIBLE
    return said + SATURATED_BY_CONTROLLER.format(demand=case.peak_wheel_demand, step=case.config.step)


def note_coarse_step(case):
    """A step too coarse for the controller's bandwidth makes its sampled steering loop unstable: say so, first.

    Only for a controller with the parameters omega_n and zeta (the integral
    controller's reference model, eq. 17): its loop sampled at h is stable while
    omega_n h < 2 (sqrt(1 + zeta^2) - zeta) (rover_cosim.mechanisms.steering).
    """
    from .mechanisms import max_stable_step, stable_omega_n_h

    params, h = case.parameters["controller"], case.config.step
    omega_n, zeta = params.get("omega_n"), params.get("zeta")
    if not all(isinstance(v, (int, float)) and math.isfinite(v) and v > 0 for v in (omega_n, zeta)):
        return None
    bound = stable_omega_n_h(zeta)
    if omega_n * h < bound:
        return None
    return COARSE_STEP.format(step=h, omega_n_h=omega_n * h, omega_n=omega_n, bound=bound, zeta=zeta,
                              max_step=max_stable_step(omega_n, zeta))


def note_unused_guidance(case):
    """--guidance only reaches a controller with a `guidance` parameter (a swapped-in one may have none)."""
    if case.config.guidance != "tracking" and "guidance" not in case.parameters["controller"]:
        return UNUSED_GUIDANCE.format(guidance=case.config.guidance, fmu=Path(case.fmus["controller"]).name)
    return None


def controller_name(case):
    """The controller's name in the summary: its FMU's modelName, else the file's stem."""
    from .components import read_fmu

    return read_fmu(case.fmus["controller"]).modelName or Path(case.fmus["controller"]).stem


def summary(case, metrics, result):
    """The summary of a run of ``case``: what ran, its time scale, the metrics lines and the wall time."""
    m = metrics
    controller = controller_name(case)
    # --guidance reaches only a controller with that parameter (the integral controller)
    guidance = f", guidance {case.config.guidance}" if "guidance" in case.parameters["controller"] else ""
    lines = [
        f"path {case.config.path}, controller {controller}{guidance}, start {case.config.start}, "
        f"{case.config.algorithm}, h = {case.config.step:g} s, {result.steps} steps to t = {result.end_time:.6g} s",
        *([f"path table        {case.path_file.table.describe()}; SHA-256 {case.path_file.sha256}"]
          if case.path_file is not None else []),
        f"time scale        s = {case.time_scale:g}  (auto: {case.auto_time_scale:g})",
        *metrics_lines(m),
        f"wall time         {result.wall_time:.2f} s ({1e6 * result.wall_time / max(result.steps, 1):.1f} us per step)",
    ]
    return "\n".join(lines)


def system_summary(system, algorithm, metadata, result, metrics):
    """The summary of a run of the SSP file ``system``: what ran, the metrics lines, the final pose, the wall time."""
    lines = [f"system {system}, {algorithm}, h = {metadata['step']:g} s, {result.steps} steps "
             f"to t = {result.end_time:.6g} s"]
    if metrics is not None:
        lines += metrics_lines(metrics)
    if result.last_row is not None:
        lines.append("final             " + ", ".join(f"{c} = {result.last_row[i]:.17g}" for i, c in
                                                       enumerate(result.columns) if c in ("x", "y", "theta")))
    lines.append(f"wall time         {result.wall_time:.2f} s")
    return "\n".join(lines)
