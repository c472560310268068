"""BENCHMARK.md from results.json: the facts its sentences state, computed from the numbers; the prose is a template.

:func:`render_markdown` fills ``templates/BENCHMARK.md.j2`` (rendered by
:mod:`rover_cosim.templating`) from :func:`markdown_context`, a dict of numbers,
names, lists and flags selected or computed from ``results`` alone.  Where a
sentence is chosen among variants by the data, the template chooses, on the
flags here; no function of this module returns a sentence.
"""
import math

from rover_models.kinematics import WHEEL_BASE
from rover_models.trajectories import FEASIBILITY_MARGIN

from .benchmark import (COMMAND, RETUNED, ROUND_OFF_M, SAME, SHORT_NAMES, _ran_in, _scenario, _settled,
                        _worst_settled, cases_for, rover5_sentences, rover5_section, why)
from .scenario import RunConfig
from .templating import SMALLEST_SHARE_SHOWN

#: A run's settled error is "within 5 %" of another's (its nominal run's, the position bias) within this.
NEAR = 0.05

TEMPLATE_NAME = "BENCHMARK.md.j2"


def render_markdown(results):
    """BENCHMARK.md from the results dict alone (every number on the page comes from ``results``).

    Raises
    ------
    jinja2.UndefinedError
        When ``results`` lacks a value the page states.
    """
    from .templating import render

    return render(TEMPLATE_NAME, markdown_context(results)).rstrip() + "\n"


def short_name(controller):
    """How the sentences name a controller: "Integral", "PID", "PID (retuned)"; an FMU of the user's by its label."""
    if controller.endswith(RETUNED):
        return short_name(controller[:-len(RETUNED)]) + RETUNED
    return SHORT_NAMES.get(controller, controller)


def _is_rover5(s):
    """Whether scenario ``s`` (a dict) is one of the Rover 5's: a plant of its own, or the odometry."""
    return bool(s.get("plant") or s.get("sensor_fmu"))


def markdown_context(results):
    """The values BENCHMARK.md.j2 prints, selected from ``results``, and the facts its sentences choose by."""
    st = results["settings"]
    facts = results["path_facts"]
    retuned = results.get("retuned", {})
    example_scenarios = [x for x in results["scenarios"] if not _is_rover5(x)] or results["scenarios"]
    example_scenario = example_scenarios[-1]["name"] if example_scenarios else "nominal"
    example = next((c for c in cases_for(results, example_scenario, "PIDController", "II")
                    if c["status"] == "complete"), None)
    return {
        "version": results["rover_cosim_version"],
        "command": results.get("generated_by") or COMMAND,
        "default_command": COMMAND,
        "published": [c for c in results["controllers"] if c not in retuned],
        "controllers": results["controllers"],
        "retuned": retuned,
        "short": {c: short_name(c) for c in results["controllers"]},
        "paths": results["paths"],
        "laps": [{"path": p, **facts[p]} for p in results["paths"] if p in facts],
        "feasibility_margin": FEASIBILITY_MARGIN,
        "default_step_s": RunConfig.step,
        "wheel_base_m": WHEEL_BASE,
        "run_count": len(results["cases"]),
        "settle_s": st["settle_time_s"],
        "tube_m": st["tube_m"],
        "stop_time_s": st["stop_time_s"],
        "trace_bins": st["trace_bins"],
        "round_off_m": ROUND_OFF_M,
        "same": SAME - 1,
        "near": NEAR,
        "smallest_shown": SMALLEST_SHARE_SHOWN,
        "has_offset_scenario": any(x["name"] == "offset" for x in results["scenarios"]),
        "motors_measured": any("motors" in c for c in results["cases"]),
        "battery_V": results.get("rover5", {}).get("motors", {}).get("V_bat_V"),
        "scenarios": [_scenario_context(results, s) for s in results["scenarios"]],
        "rover5_section": "\n".join(rover5_section(results)),
        "failed": [c for c in results["cases"] if c["status"] != "complete"],
        "example_scenario": example_scenario,
        "example": example,
    }


def _scenario_context(results, s):
    """One scenario's section: its definition, its ranking with each controller's case per path, its facts."""
    name = s["name"]
    rows = [{**r, "cases": [next(iter(cases_for(results, name, r["controller"], p)), None) for p in results["paths"]]}
            for r in results["rankings"][name]]
    return {
        **s,
        "plant": s.get("plant"),
        "sensor_fmu": s.get("sensor_fmu"),
        "rows": rows,
        "motors": any("motors" in c for c in cases_for(results, name)),
        "figure": results["figures"].get(name),
        "findings": findings(results, name),
        "rover5_text": " ".join(rover5_sentences(results, name)),
        "why": " ".join(why(results, name)),
    }


def findings(results, scenario):
    """What the paragraph of ``scenario`` states, as facts: its ranking, the tube, saturation, effort, and what
    the scenario itself implies (the offset forgotten, the bias left, the demand beyond the limit, the step)."""
    results = _ran_in(results, scenario)
    ranks = results["rankings"][scenario]
    paths = results["paths"]
    s = _scenario(results, scenario)
    metric = s["rank_by"]
    ranked = [r for r in ranks if r["worst"] is not None and not r["failed"]]
    f = {"metric": metric, "first": ranked[0] if ranked else None, "rest": ranked[1:],
         "all_round_off": bool(ranked) and metric == "settled_rms_error_m" and ranked[-1]["worst"] < ROUND_OFF_M,
         "last": None, "last_ratio": None, "close": [],
         "unranked": [r for r in ranks if r["failed"] or r["worst"] is None]}
    if len(ranked) > 1:
        a, last = ranked[0]["worst"], ranked[-1]
        if a > 0 and last["worst"] > SAME * a:
            f.update(last=last["controller"], last_ratio=last["worst"] / a)
        f["close"] = [(x["controller"], y["controller"]) for x, y in zip(ranked, ranked[1:])
                      if x["worst"] > 0 and y["worst"] <= SAME * x["worst"]]
    done = [c for c in cases_for(results, scenario) if c["status"] == "complete"]
    f["done"] = bool(done)
    f.update(_tube_facts(results, done))
    f["saturation"] = _saturation_facts(done)
    f["effort"] = _effort_facts(done, paths)
    nominal = any(x["name"] == "nominal" for x in results["scenarios"]) and scenario != "nominal"
    f["offset_kept_by"] = _offset_kept_by(results, done) if s["offset"] is not None and nominal and done else None
    bias = math.hypot((s["sensor"] or {}).get("bias_x", 0.0), (s["sensor"] or {}).get("bias_y", 0.0))
    f["position_bias_m"] = bias if bias > 0 and done else None
    f["settle_within_bias"] = [c for c in results["controllers"] if _settles_at(results, scenario, c, bias)]
    facts = results["path_facts"]
    over = [{"path": p, "fraction": facts[p]["demand_over_limit"].get(scenario, 0.0)} for p in paths if p in facts]
    f["demand_over_limit"] = over if any(o["fraction"] for o in over) else []
    f["step_ratios"] = _ratios(results, scenario, "nominal") if s["step"] is not None and nominal else []
    return f


def _tube_facts(results, done):
    """The last run to enter the tube (when every run does), or the runs that end outside it, grouped:
    [{"everyone": all controllers, "controllers": [...], "paths": [...]}] by the paths where each does."""
    never = [c for c in done if c["metrics"]["tube_time_s"] is None]
    late = max(done, key=lambda c: c["metrics"]["tube_time_s"]) if done and not never else None
    by_controller = {}
    for c in never:
        by_controller.setdefault(c["controller"], []).append(c["path"])
    groups = {}
    for controller, where in by_controller.items():
        groups.setdefault(tuple(where), []).append(controller)
    return {"last_into_tube": late, "always_in_tube": late is not None and late["metrics"]["tube_time_s"] == 0,
            "outside_tube": [{"everyone": len(controllers) == len(results["controllers"]), "controllers": controllers,
                              "paths": list(where)} for where, controllers in groups.items()]}


def _saturation_facts(done):
    """The run whose wheel commands are saturated most often, that share, and whether it is 0 or too small to show."""
    if not done:
        return None
    top = max(done, key=lambda c: c["metrics"]["saturated_fraction"] or 0.0)
    fraction = top["metrics"]["saturated_fraction"] or 0.0
    return {"case": top, "fraction": fraction, "none": fraction == 0,
            "too_small_to_show": fraction < SMALLEST_SHARE_SHOWN / 2}


def _effort_facts(done, paths):
    """The least and the most effort summed over the paths (controllers with a run on every path), or None."""
    effort = {}
    for c in done:
        effort.setdefault(c["controller"], []).append(c["metrics"]["effort_m2_s3"])
    full = {k: sum(v) for k, v in effort.items() if len(v) == len(paths)}
    if len(full) <= 1:
        return None
    lo, hi = min(full, key=full.get), max(full, key=full.get)
    return {"least": lo, "least_m2_s3": full[lo], "most": hi, "most_m2_s3": full[hi],
            "about_same": full[lo] > 0 and full[hi] <= SAME * full[lo],
            "ratio": full[hi] / full[lo] if full[lo] > 0 else None}


def _offset_kept_by(results, done):
    """The runs after an offset start whose settled RMS error is not within NEAR of their nominal run's (and not
    both round-off): [{"controller", "path", "value_m", "nominal_m"}]."""
    kept = []
    for c in done:
        ref = _settled(results, "nominal", c["controller"], c["path"])
        value = c["metrics"]["settled_rms_error_m"]
        if not (ref is not None and value is not None and (abs(value - ref) <= NEAR * ref or
                                                           max(value, ref) < ROUND_OFF_M)):
            kept.append({"controller": c["controller"], "path": c["path"], "value_m": value, "nominal_m": ref})
    return kept


def _settles_at(results, scenario, controller, bias):
    """Whether every path's settled RMS error of ``controller`` is within NEAR of ``bias`` (a length > 0)."""
    cases = cases_for(results, scenario, controller)
    return bias > 0 and len(cases) == len(results["paths"]) and all(
        c["status"] == "complete" and c["metrics"]["settled_rms_error_m"] is not None
        and abs(c["metrics"]["settled_rms_error_m"] / bias - 1) <= NEAR for c in cases)


def _ratios(results, scenario, against, controllers=None):
    """[{"controller", "ratio"}]: each controller's worst settled RMS error in ``scenario`` over ``against``'s."""
    out = []
    for c in results["controllers"] if controllers is None else controllers:
        here, ref = _worst_settled(results, scenario, c), _worst_settled(results, against, c)
        if here is not None and ref:
            out.append({"controller": c, "ratio": here / ref})
    return out
