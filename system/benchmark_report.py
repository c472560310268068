"""BENCHMARK.md from results.json: the facts its sentences state, computed from the numbers; the prose is a template.

:func:`render_markdown` fills ``templates/BENCHMARK.md.j2`` (rendered by
:mod:`rover_cosim.templating`) from :func:`markdown_context`, a dict of numbers,
names, lists and flags selected or computed from ``results`` alone.  Where a
sentence is chosen among variants by the data, the template chooses, on the
flags here; no function of this module returns a sentence.
"""
from rover_models.kinematics import WHEEL_BASE
from rover_models.trajectories import FEASIBILITY_MARGIN

from .benchmark import (COMMAND, RETUNED, ROUND_OFF_M, SHORT_NAMES, cases_for, why, sentences, rover5_sentences,
                        rover5_section)
from .scenario import RunConfig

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
        "paragraph": " ".join(sentences(results, name) + rover5_sentences(results, name)),
        "why": " ".join(why(results, name)),
    }
