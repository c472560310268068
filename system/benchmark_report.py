"""BENCHMARK.md from results.json: the facts its sentences state, computed from the numbers; the prose is a template.

:func:`render_markdown` fills ``templates/BENCHMARK.md.j2`` (rendered by
:mod:`rover_cosim.templating`) from :func:`markdown_context`, a dict of numbers,
names, lists and flags selected or computed from ``results`` alone.  Where a
sentence is chosen among variants by the data, the template chooses, on the
flags here; no function of this module returns a sentence.
"""
import math

from rover_models.kinematics import WHEEL_BASE
from rover_models.trajectories import FEASIBILITY_MARGIN, PATHS, make_trajectory

from . import mechanisms
from .benchmark import COMMAND, MECHANISM_LAWS, NEAR_LIMIT_SIGMAS, PID_INTEGRAL_GAINS, RETUNED, ROUND_OFF_M, cases_for, scenario_entry, short_name
from .rover5 import PUBLISHED
from .scenario import RunConfig
from .templating import SMALLEST_SHARE_SHOWN, share, times_all

#: Two values within this factor of each other are "about the same" in the sentences.
SAME = 1.1
#: A run's peak motor voltage is "the steady voltage of a track at the path's top speed" within this, V.
STEADY_V = 0.05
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


def _settled(results, scenario, controller, path):
    case = next(iter(cases_for(results, scenario, controller, path)), None)
    if case is None or case["status"] != "complete":
        return None
    return case["metrics"]["settled_rms_error_m"]


def _worst_settled(results, scenario, controller):
    values = [_settled(results, scenario, controller, p) for p in results["paths"]]
    return max(values) if values and None not in values else None


def _ran_in(results, scenario):
    """``results`` with only the controllers that ran in ``scenario`` (retuned variants run in some only)."""
    return {**results, "controllers": [c for c in results["controllers"] if cases_for(results, scenario, c)]}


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
        # each path's period in the paper's time (PATHS: 1 for a circle of path I, 2 for the Lissajous II, III)
        "laps": [{"path": p, **facts[p], "paper_period": PATHS[p][2] if p in PATHS else facts[p]["period_s"] /
                  facts[p]["time_scale"]} for p in results["paths"] if p in facts],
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
        "effort_on_motors": effort_on_motors(results),
        "scenarios": [_scenario_context(results, s) for s in results["scenarios"]],
        "rover5": rover5_section_facts(results),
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
        "rover5": rover5_findings(results, name),
        "why": mechanism_findings(results, name),
    }


def findings(results, scenario):
    """What the paragraph of ``scenario`` states, as facts: its ranking, the tube, saturation, effort, and what
    the scenario itself implies (the offset forgotten, the bias left, the demand beyond the limit, the step)."""
    results = _ran_in(results, scenario)
    ranks = results["rankings"][scenario]
    paths = results["paths"]
    s = scenario_entry(results, scenario)
    metric = s["rank_by"]
    ranked = [r for r in ranks if r["worst"] is not None and not r["failed"]]
    f = {"metric": metric, "first": ranked[0] if ranked else None, "rest": ranked[1:],
         "all_round_off": bool(ranked) and metric == "settled_rms_error_m" and ranked[-1]["worst"] < ROUND_OFF_M,
         "last": None, "last_ratio": None, "close": [], "all_close": None,
         "unranked": [r for r in ranks if r["failed"] or r["worst"] is None]}
    if len(ranked) > 1:
        a, last = ranked[0]["worst"], ranked[-1]
        if a > 0 and last["worst"] > SAME * a:
            f.update(last=last["controller"], last_ratio=last["worst"] / a)
        f["close"] = _close_groups(ranked)
        if a > 0 and last["worst"] <= SAME * a:
            f.update(close=[], all_close={"count": len(ranked), "spread": last["worst"] / a - 1})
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


def _close_groups(ranked):
    """The runs of the ranking (best first) "about the same", as groups of controllers: from the best on, each group
    is the longest run of consecutive controllers whose last is within SAME of its first (so every two in it are,
    which a chain of pairs within SAME would not say); groups of one are left out."""
    groups, i = [], 0
    while i < len(ranked):
        j = i
        while j + 1 < len(ranked) and ranked[i]["worst"] > 0 and ranked[j + 1]["worst"] <= SAME * ranked[i]["worst"]:
            j += 1
        if j > i:
            groups.append([r["controller"] for r in ranked[i:j + 1]])
        i = j + 1
    return groups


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
            "too_small_to_show": fraction < SMALLEST_SHARE_SHOWN / 2,
            "at": _tied(done, lambda c: c["metrics"]["saturated_fraction"] or 0.0, share)}


def _tied(done, value, printed):
    """The runs of ``done`` whose ``value`` prints (``printed``, the page's format) as the largest does, grouped:
    ``every_run`` when all do, else ``groups`` [{"controllers", "everyone": every controller that ran, "paths"}],
    the paths where the same controllers are at the top said once, in the order of the runs."""
    top = printed(max(value(c) for c in done))
    at = [c for c in done if printed(value(c)) == top]
    by_path = {}
    for c in at:
        by_path.setdefault(c["path"], []).append(c["controller"])
    groups = {}
    for path, controllers in by_path.items():
        groups.setdefault(tuple(controllers), []).append(path)
    ran = {c["controller"] for c in done}
    return {"every_run": len(at) == len(done),
            "groups": [{"controllers": list(k), "everyone": set(k) == ran, "paths": v} for k, v in groups.items()]}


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
            # the two print the same (the template's num: 3 significant digits)
            "printed_same": format(full[lo], ".3g") == format(full[hi], ".3g"),
            "ratio": full[hi] / full[lo] if full[lo] > 0 else None}


def _kinematic_twin(results, s):
    """The scenario that is ``s`` (a dict, on RoverPlantDynamic) on the kinematic plant: the same sensor, sets, step
    and offset, no plant of its own (dynamic: nominal; dynamic-odometry: odometry), or None."""
    keys = ("sensor", "sensor_fmu", "sets", "step", "offset")
    return next((k["name"] for k in results["scenarios"] if not k.get("plant")
                 and all(k.get(x) == s.get(x) for x in keys)), None)


def effort_on_motors(results):
    """Effort on RoverPlantDynamic against the kinematic plant, for the Metrics' definition: the monitor differences
    the plant's v_L, v_R, which on RoverPlantDynamic are the track speeds after the motors, not the held commands.
    The controller with the most effort summed over the paths on the kinematic plant, among those with a run on
    every path of a motor scenario and of its kinematic twin (:func:`_kinematic_twin`): both sums, and its largest
    share of steps with a command at the limit on the motors.  None without such a pair."""
    best = None
    for s in results["scenarios"]:
        twin = _kinematic_twin(results, s) if s.get("plant") else None
        if twin is None:
            continue
        for c in results["controllers"]:
            runs = {n: [x for x in cases_for(results, n, c) if x["status"] == "complete"] for n in (twin, s["name"])}
            if any(len(v) != len(results["paths"]) for v in runs.values()):
                continue
            kinematic, motors = (sum(x["metrics"]["effort_m2_s3"] for x in runs[n]) for n in (twin, s["name"]))
            if best is None or kinematic > best["kinematic_m2_s3"]:
                best = {"controller": c, "kinematic": twin, "motors": s["name"], "kinematic_m2_s3": kinematic,
                        "motors_m2_s3": motors, "ratio": kinematic / motors if motors > 0 else None,
                        "saturated": max(x["metrics"]["saturated_fraction"] or 0.0 for x in runs[s["name"]])}
    return best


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


# -- why: the mechanisms behind the numbers ---------------------------------------------------------

#: A prediction "agrees" with its measurement when within this relative difference (stated in the sentences).
AGREE = 0.05
#: How close the parked robot's error (rover_cosim.mechanisms.step_loss, P1) must come to the runs': the robot
#: wanders a few tenths of a metre from its start, against errors of metres (tests/test_mechanisms_step_loss.py).
PARKED_AGREE = 0.10
#: An effort below this (m²/s³) is round-off: path I's wheel speeds are constant.
EFFORT_ROUND_OFF = 1e-12
#: How much wider tests/test_mechanisms.py makes the sliding-mode boundary layers (the noise scenario).
WIDER_LAYERS = 10


def mechanism_findings(results, scenario):
    """The facts the "why" paragraph of ``scenario`` states (None: it has none), from its runs and
    ``results["mechanisms"]``; ``kind`` names the mechanism (the scenario it explains).

    Each mechanism is derived in :mod:`rover_cosim.mechanisms` and checked
    against runs in tests/test_mechanisms.py; a sentence that sets a
    prediction beside a measurement says how close they are, and claims the
    mechanism only when they agree within :data:`AGREE` (the fact ``agree``).
    """
    facts = results.get("mechanisms") or {}
    kinds = {"nominal": ("hold_delay", _hold_delay), "offset": ("offset", _offset_decay), "noise": ("noise", _noise),
             "bias": ("bias", _bias_balance), "mismatch": ("mismatch", _mismatch), "tight": ("tight", _tight),
             "h5": ("step", _step_stability), "h20": ("step", _step_stability)}
    if scenario not in kinds:
        return None
    kind, fn = kinds[scenario]
    found = fn(_ran_in(results, scenario), scenario, facts)
    return None if found is None else {"kind": kind, **found, "efforts": _efforts(_ran_in(results, scenario),
                                                                                  scenario, facts)}


def _metrics_of(results, scenario, controller, path):
    case = next(iter(cases_for(results, scenario, controller, path)), None)
    return case["metrics"] if case is not None and case["status"] == "complete" else None


def _agreement(pairs):
    """The largest |measured / predicted - 1| of (predicted, measured) pairs, or None if one is missing."""
    if not pairs or any(p is None or m is None or p <= 0 for p, m in pairs):
        return None
    return max(abs(m / p - 1.0) for p, m in pairs)


def _worst_path(results, scenario, controller):
    r = next((r for r in results["rankings"].get(scenario, []) if r["controller"] == controller), None)
    return r["worst_path"] if r else None


def _hold_delay(results, scenario, facts):
    """The sample-and-hold delay against the settled errors of nominal: the paths where it is zero (round-off),
    and each controller's worst path, predicted and measured."""
    found = _delay_against_runs(results, scenario, facts.get("hold_delay"))
    if found is None:
        return None
    zero, dev, worst = found
    return {"round_off_paths": zero, "deviation": dev, "agree": dev is not None and dev <= AGREE,
            "worst": [{"controller": c, "path": path, "predicted_m": p, "measured_m": m}
                      for c, (path, p, m) in sorted(worst.items(), key=lambda kv: kv[1][2])],
            "sliding_mode_least": "SlidingModeController" in worst and len(worst) > 1
            and min(worst, key=lambda c: worst[c][1]) == "SlidingModeController",
            "integral_action": _integral_action(facts, worst) if dev is not None and dev <= AGREE else None,
            "integral": _integral_sampling(results, facts), "path_effort": _path_effort(results, scenario, facts)}


def _path_effort(results, scenario, facts):
    """Every run's effort against the path's own (``path_effort``, eq. E1 of rover_cosim.mechanisms.efforts): the
    paths' values, where they are round-off, and the largest relative difference on the others; None without them."""
    f = facts.get("path_effort")
    if not f or any(p not in f for p in results["paths"]):
        return None
    pairs, zero = [], []
    for p in results["paths"]:
        measured = [m["effort_m2_s3"] for m in (_metrics_of(results, scenario, c, p) for c in results["controllers"])
                    if m is not None]
        if f[p] < EFFORT_ROUND_OFF and all(x < EFFORT_ROUND_OFF for x in measured):
            zero.append(p)
        else:
            pairs += [(f[p], x) for x in measured]
    dev = _agreement(pairs)
    return {"paths": [{"path": p, "effort_m2_s3": f[p]} for p in results["paths"] if p not in zero],
            "round_off_paths": zero, "deviation": dev, "agree": dev is not None and dev <= AGREE}


def _delay_against_runs(results, scenario, delay):
    """``delay`` ({controller: {path: predicted settled RMS error}}, rover_cosim.mechanisms.hold_delay_error) against
    the runs of ``scenario``: (the paths where it is round-off, the largest relative difference elsewhere, each
    controller's worst path as (path, predicted, measured)), or None without a prediction."""
    rows = []
    for controller, by_path in (delay or {}).items():
        for path, predicted in by_path.items():
            m = _metrics_of(results, scenario, controller, path)
            if predicted is not None:
                rows.append((controller, path, predicted, m["settled_rms_error_m"] if m else None))
    if not rows:
        return None
    zero = sorted({p for _, p, pred, meas in rows if pred < ROUND_OFF_M})
    if any(meas is None or meas >= ROUND_OFF_M for _, p, _, meas in rows if p in zero):
        zero = []
    modelled = [r for r in rows if r[2] >= ROUND_OFF_M]
    dev = _agreement([(pred, meas) for _, _, pred, meas in modelled])
    worst = {}
    if dev is not None:
        for controller, path, pred, meas in modelled:
            if controller not in worst or meas > worst[controller][2]:
                worst[controller] = (path, pred, meas)
    return zero, dev, worst


def _step_hold_delay(results, scenario, facts):
    """The other laws at a coarser step: the sample-and-hold delay (as in nominal) at the scenario's step against
    their settled errors, with each controller's worst path and its ratio to nominal's error there; None without
    the facts."""
    found = _delay_against_runs(results, scenario, (facts.get("hold_delay_steps") or {}).get(scenario))
    if found is None or found[1] is None:
        return None
    _, dev, worst = found
    rows = []
    for c, (path, p, m) in sorted(worst.items(), key=lambda kv: kv[1][2]):
        base = _metrics_of(results, "nominal", c, path)
        nominal = (facts.get("hold_delay") or {}).get(c, {}).get(path)
        rows.append({"controller": c, "path": path, "predicted_m": p, "measured_m": m,
                     "predicted_ratio": p / nominal if nominal else None,
                     "measured_ratio": m / base["settled_rms_error_m"] if base else None})
    step = scenario_entry(results, scenario)["step"]
    return {"deviation": dev, "agree": dev <= AGREE, "worst": rows, "half_step_s": step / 2.0 if step else None}


def _integral_action(facts, worst):
    """What each law's integral action does to its sample-and-hold error, on its worst path: the error's parts
    (along, across the track) with and without its integrators (``hold_delay_integral``), the ratio, which part
    they leave (within SAME of each other), and the order of the laws without integral action against with."""
    f = facts.get("hold_delay_integral") or {}
    laws = []
    for controller, (path, _, _) in sorted(worst.items(), key=lambda kv: kv[1][2]):
        entry = (f.get(controller) or {}).get(path)
        if entry is None:
            return None
        w, wo = entry["with"], entry["without"]
        laws.append({"controller": controller, "path": path, "with_m": w["rms_m"], "without_m": wo["rms_m"],
                     "ratio": wo["rms_m"] / w["rms_m"], "along_with_m": w["along_m"], "along_without_m": wo["along_m"],
                     "cross_with_m": w["cross_m"], "cross_without_m": wo["cross_m"],
                     "integrates": wo["rms_m"] != w["rms_m"],
                     "leaves_cross": wo["cross_m"] <= SAME * w["cross_m"] and w["cross_m"] > w["along_m"]})
    with_order = [x["controller"] for x in sorted(laws, key=lambda x: x["with_m"])]
    without = sorted(laws, key=lambda x: x["without_m"])
    same = [x["controller"] for x in without] == with_order
    lead = None
    if same and len(laws) > 1:
        first, second = without[0], without[1]
        lead = {"first": first["controller"], "second": second["controller"],
                "without": second["without_m"] / first["without_m"], "with": second["with_m"] / first["with_m"]}
    return {"laws": laws, "without": [{"controller": x["controller"], "m": x["without_m"]} for x in without],
            "same_order": same, "lead": lead}


def _integral_sampling(results, facts):
    """The integral controller's sampling (``integral_sampling``) against its settled errors in nominal and h5:
    the paths modelled (those not round-off), how close, and its worst nominal path's parts."""
    f = facts.get("integral_sampling")
    if not f or "nominal" not in f:
        return None
    rows = []
    for scenario in ("nominal", "h5"):
        for path, entry in (f.get(scenario) or {}).items():
            m = _metrics_of(results, scenario, "IntegralController", path)
            rows.append((scenario, path, entry["predicted_m"], m["settled_rms_error_m"] if m else None))
    modelled = [r for r in rows if r[2] >= ROUND_OFF_M or (r[3] is not None and r[3] >= ROUND_OFF_M)]
    dev = _agreement([(pred, meas) for _, _, pred, meas in modelled])
    if dev is None:
        return None
    shown = {}
    for scenario, path, pred, meas in modelled:
        if scenario not in shown or meas > shown[scenario]["measured_m"]:
            shown[scenario] = {"scenario": scenario, "path": path, "predicted_m": pred, "measured_m": meas}
    nominal = shown.get("nominal")
    if nominal is None:
        return None
    parts = f["nominal"][nominal["path"]]
    h5 = next((x for x in results["scenarios"] if x["name"] == "h5"), None) and scenario_entry(results, "h5")
    return {"h5_step_s": h5["step"] if h5 and shown.get("h5") else None, "deviation": dev, "agree": dev <= AGREE, "paths": sorted({p for s, p, _, _ in modelled if s == "nominal"}),
            "nominal": nominal, "h5": shown.get("h5"), "tau": f["tau"], "k_p": f["k_p"],
            "speed_model_1_s": 1 / f["tau"],
            "speed_only_m": parts["speed_only_m"], "continuous_m": parts["continuous_m"]}


def _offset_decay(results, scenario, facts):
    """How the error decays after the offset start: the integral controller's decay from the wide tube to the
    tube against ln(ratio)/k_p; the others' on a slow path against a steady one; the start on the costliest path."""
    f = facts.get("integral_offset")
    if not f or "IntegralController" not in results["controllers"]:
        return None
    wide = None
    times = {}
    for c in results["controllers"]:
        for p in results["paths"]:
            m = _metrics_of(results, scenario, c, p)
            if m is None or m.get("wide_tube_time_s") is None or m["tube_time_s"] is None:
                continue
            wide = m["wide_tube_m"]
            times[c, p] = (m["wide_tube_time_s"], m["tube_time_s"] - m["wide_tube_time_s"])
    mine = [times.get(("IntegralController", p)) for p in results["paths"]]
    if wide is None or None in mine:
        return None
    dev = _agreement([(f["decay_time_s"], t[1]) for t in mine])
    out = {"wide_tube_m": wide, "decays_s": [t[1] for t in mine], "deviation": dev, "agree": dev <= AGREE,
           "ratio": f["ratio"], "decay_time_s": f["decay_time_s"], "k_p": f["k_p"], "per_metre": [], "start": None,
           "clipped": _offset_clipped(results, scenario, facts), "tail": _offset_tail(results, scenario, f)}
    if not out["agree"]:
        return out
    others = [c for c in results["controllers"] if c != "IntegralController"]
    slow = max(results["paths"], key=lambda p: max((times.get((c, p), (0, 0))[1] for c in others), default=0))
    steady = next((p for p in results["paths"] if p != slow and all((c, p) in times for c in others)), None)
    pairs = [(c, times[c, slow][1], times[c, steady][1]) for c in others if (c, slow) in times and steady
             and (c, steady) in times]
    if pairs and all(a > b for _, a, b in pairs):
        out["per_metre"] = [{"controller": c, "slow_path": slow, "slow_s": a, "steady_path": steady, "steady_s": b}
                            for c, a, b in pairs]
    start = min(results["paths"], key=lambda p: -max((times.get((c, p), (0, 0))[0] for c in others), default=0))
    if ("IntegralController", start) in times:
        late = [c for c in others if (c, start) in times and times[c, start][0] > times["IntegralController", start][0]]
        if late:
            saturated = {c: _metrics_of(results, scenario, c, start)["saturated_fraction"]
                         for c in late + ["IntegralController"]}
            out["start"] = {"path": start, "integral_s": times["IntegralController", start][0],
                            "integral_saturated": saturated["IntegralController"],
                            "late": [{"controller": c, "wide_tube_s": times[c, start][0], "saturated": saturated[c]}
                                     for c in late],
                            "unclipped": _offset_unclipped(late, (facts.get("offset_start") or {}).get(start),
                                                           times, start),
                            "ranking": _offset_ranking(results["controllers"],
                                                       (facts.get("offset_start") or {}).get(start), times, start)}
    return out


def _offset_clipped(results, scenario, facts):
    """The clipping laws' clipped continuous loops from the offset start (``mechanisms["offset_clipped"]``) against
    the runs on every path: the times into the tube and the shares of the steps at the limit; and, when the loops
    give the runs' times within AGREE, the PID's without its integral action and with its integrators left free
    while clipped, on its worst path, beside its law unclipped (``mechanisms["offset_start"]``).  None without the
    facts or a run."""
    f = facts.get("offset_clipped")
    laws = [c for c in results["controllers"] if c in MECHANISM_LAWS and MECHANISM_LAWS[c][0] != "integral"]
    if not f or not laws:
        return None
    rows, pairs, shares = [], [], []
    for c in laws:
        paths = []
        for p in results["paths"]:
            m, x = _metrics_of(results, scenario, c, p), (f.get(p) or {}).get(c)
            if m is None or x is None or m["tube_time_s"] is None or x["tube_s"] is None:
                return None
            paths.append({"path": p, "predicted_s": x["tube_s"], "measured_s": m["tube_time_s"],
                          "predicted_share": x["saturated_fraction"], "measured_share": m["saturated_fraction"]})
            pairs.append((x["tube_s"], m["tube_time_s"]))
            shares.append(abs(x["saturated_fraction"] - m["saturated_fraction"]))
        rows.append({"controller": c, "paths": paths})
    dev = _agreement(pairs)
    out = {"rows": rows, "deviation": dev, "agree": dev <= AGREE, "share_deviation": max(shares), "pid": None}
    ranking = {r["controller"]: r for r in results["rankings"].get(scenario, [])}
    pid = ranking.get("PIDController")
    if not out["agree"] or pid is None or pid["worst"] is None:
        return out
    worst = pid["worst_path"]
    x = f[worst]["PIDController"]
    without = [f[p]["PIDController"]["without_integral"]["tube_s"] for p in results["paths"]]
    if None in without:
        return out
    top = max(zip(without, results["paths"]))
    others = [r for c, r in ranking.items() if c != "PIDController" and r["worst"] is not None]
    unclipped = ((facts.get("offset_start") or {}).get(worst) or {}).get("PIDController", {}).get("tube_s")
    out["pid"] = {"path": worst, "run_s": pid["worst"], "predicted_s": x["tube_s"],
                  "without_s": x["without_integral"]["tube_s"], "without_paths": without,
                  "without_worst_s": top[0], "without_worst_path": top[1],
                  "last": all(pid["worst"] >= r["worst"] for r in others),
                  "would_be_first": all(top[0] < r["worst"] for r in others),
                  "ahead_of": sorted((r for r in others if top[0] < r["worst"]), key=lambda r: r["worst"])[:1],
                  "unclipped_s": unclipped, "free_s": x["integrators_free"]["tube_s"],
                  "zeroed": list(PID_INTEGRAL_GAINS), "zeroed_value": 0.0}
    return out


def _offset_tail(results, scenario, f):
    """The integral controller on its worst path after the offset start: its settled error against its decay's tail
    from the tube's edge at its run's tube time (rover_cosim.mechanisms.offset_start.decay_tail), with the delay
    against its ideal decay and where its pivot turn ends (``mechanisms["efforts"]``, efforts.pivot_release); None
    unless the tail is above its nominal run's settled RMS error (else it is not seen)."""
    from .mechanisms.offset_start import decay_tail

    path = _worst_path(results, scenario, "IntegralController")
    case = next(iter(cases_for(results, scenario, "IntegralController", path)), None) if path else None
    m = _metrics_of(results, scenario, "IntegralController", path) if path else None
    start = ((results["mechanisms"].get("offset_start") or {}).get(path) or {}).get("IntegralController")
    if not m or not start or m["tube_time_s"] is None or m["settled_rms_error_m"] is None:
        return None
    st = results["settings"]
    tail = decay_tail(f["k_p"], start["start_error_m"], st["tube_m"], m["tube_time_s"], st["settle_time_s"],
                      case["stop_time"])
    nominal = _settled(results, "nominal", "IntegralController", path)
    if nominal is None or tail["rms_m"] <= nominal:
        return None
    release = ((((results["mechanisms"].get("efforts") or {}).get(scenario) or {}).get("IntegralController") or {})
               .get(path) or {}).get("release_s")
    if release is None:
        return None
    dev = _agreement([(tail["max_m"], m["settled_max_error_m"]), (tail["rms_m"], m["settled_rms_error_m"])])
    return {"path": path, **tail, "tube_s": m["tube_time_s"], "measured_max_m": m["settled_max_error_m"],
            "measured_rms_m": m["settled_rms_error_m"], "deviation": dev, "agree": dev <= AGREE,
            "decay_s": start["tube_s"], "nominal_m": nominal, "release_s": release}


def _offset_ranking(controllers, facts, times, path):
    """Every controller on ``path`` by its time into the tube: unclipped (the clipping laws' continuous laws, the
    integral controller's exp(-k_p t) decay; ``mechanisms["offset_start"]``) and as run, each order fastest first;
    None unless every controller has both."""
    if not facts or any(c not in facts or facts[c].get("tube_s") is None or (c, path) not in times
                        for c in controllers):
        return None
    def row(c, s):
        return {"controller": c, "tube_s": s}
    unclipped = sorted((row(c, facts[c]["tube_s"]) for c in controllers), key=lambda r: r["tube_s"])
    measured = sorted((row(c, sum(times[c, path])) for c in controllers), key=lambda r: r["tube_s"])
    return {"unclipped": unclipped, "measured": measured,
            "same_order": [r["controller"] for r in unclipped] == [r["controller"] for r in measured],
            "integral_start_m": (facts.get("IntegralController") or {}).get("start_error_m"), "tolerance": AGREE}


def _offset_unclipped(late, facts, times, path):
    """The late controllers' unclipped continuous laws from the offset start (``mechanisms["offset_start"]``): the
    time each comes within the wide tube and the wheel command it asks for; None unless every late one has it and
    each is sooner than its run (the limit costs the time)."""
    if not facts or any(c not in facts or facts[c]["wide_tube_s"] is None for c in late):
        return None
    rows = [{"controller": c, "wide_tube_s": facts[c]["wide_tube_s"], "peak_m_s": facts[c]["peak_command_m_s"],
             "run_s": times[c, path][0]} for c in late]
    return rows if all(r["wide_tube_s"] < r["run_s"] for r in rows) else None


def _noise(results, scenario, facts):
    """Under pose noise: the integral controller's drift on its worst path (when the lag accounts for the error
    within AGREE, and the jitter exceeds the wheel margin), and the sliding mode's re-initialisation and chatter."""
    drift = sliding = None
    f = facts.get("integral_noise")
    path = _worst_path(results, scenario, "IntegralController")
    m = _metrics_of(results, scenario, "IntegralController", path) if path else None
    p = (f or {}).get("paths", {}).get(path)
    if p and m and "radius_m" in p and m["settled_growth_m_s"] is not None and m["path_turned_rad"]:
        lag = abs(m["path_turned_rad"]) - abs(m["turned_rad"])
        arc = p["radius_m"] * lag
        outer = m["settled_mean_" + p["outer_wheel"] + "_m_s"]
        dev = abs(m["final_error_m"] / arc - 1) if arc > 0 else None
        if dev is not None and dev <= AGREE and m["settled_growth_m_s"] > 0 and p["wheel_jitter_m_s"] > p["margin_m_s"] \
                and outer < p["outer_wheel_need_m_s"]:
            rest = [(q, _metrics_of(results, scenario, "IntegralController", q)) for q in results["paths"] if q != path]
            step = next(iter(cases_for(results, scenario, "IntegralController", path)))["step"]
            drift = {"path": path, "metrics": m, "path_facts": p, "tau_s": f["tau"],
                     "turned_fraction": m["turned_rad"] / m["path_turned_rad"], "lag_rad": lag, "arc_m": arc,
                     "deviation": dev, "outer_wheel_m_s": outer,
                     "omega_n": (facts.get("integral_steering") or {}).get("omega_n"), "noise_rate_khz": 1e-3 / step,
                     "rest": [{"path": q, "near_limit_fraction": f["paths"][q]["near_limit_fraction"],
                               "settled_rms_error_m": mq["settled_rms_error_m"]}
                              for q, mq in rest if mq is not None and q in f["paths"]]}
            drift["model"] = _noise_drift(results, scenario, facts, path, p["outer_wheel"])
    s = facts.get("sliding_mode_hold")
    if s and "SlidingModeController" in results["controllers"] and s["time_constant_s"]:
        sat = {c: max((_metrics_of(results, scenario, c, q) or {}).get("saturated_fraction") or 0.0
                      for q in results["paths"]) for c in results["controllers"]}
        top = max(sat, key=sat.get)
        sliding = {**s, "gain_1_s": 1 / s["time_constant_s"], "wider": WIDER_LAYERS,
                   "wider_gain_1_s": (1 / WIDER_LAYERS) / s["time_constant_s"], "most_saturated": None}
        if top == "SlidingModeController" and sat[top] > 0:
            q = max(results["paths"], key=lambda q: (_metrics_of(results, scenario, top, q) or {}).get(
                "saturated_fraction") or 0.0)
            sliding["most_saturated"] = {"fraction": sat[top], "path": q}
    laws = _noise_laws(results, scenario, facts)
    if laws is not None and laws.get("circle"):
        laws["circle"]["sliding_free"] = _sliding_without_integrals(facts, laws["circle"])
    tube_end = _tube_at_the_end(results, scenario, f, path)
    if tube_end is not None and drift is not None:
        tube_end["reflection"] = _reflected_pair(results, scenario, facts, tube_end)
        drift["tube_end"] = tube_end
    return None if drift is None and sliding is None and laws is None else {"drift": drift, "sliding": sliding,
                                                                             "laws": laws}


def _noise_drift(results, scenario, facts, path, outer):
    """The mean-field model of the integral controller's clamped wheel states (``rover_cosim.mechanisms.noise_drift``)
    against the runs: on the drifting path ``path`` its outer wheel ``outer`` (v_L or v_R), heading turned, growth,
    final error and share at the limit; on the others the settled RMS and largest errors and the shares; and the
    model's run with half the noise. ``agree`` when every comparison is within its DRIFT_* tolerance."""
    f = facts.get("noise_drift") or {}
    model, m = (f.get("paths") or {}).get(path), _metrics_of(results, scenario, "IntegralController", path)
    if not model or not m or not m["settled_growth_m_s"] or not m["path_turned_rad"]:
        return None
    key = f"settled_mean_{outer}_m_s"
    row = {"path": path, "outer_predicted_m_s": model[key], "outer_measured_m_s": m[key],
           "turned_predicted": model["turned_rad"] / m["path_turned_rad"],
           "turned_measured": m["turned_rad"] / m["path_turned_rad"],
           "growth_predicted_m_s": model["growth_m_s"], "growth_measured_m_s": m["settled_growth_m_s"],
           "final_predicted_m": model["final_error_m"], "final_measured_m": m["final_error_m"]}
    pairs = [(row["growth_predicted_m_s"], row["growth_measured_m_s"]),
             (row["final_predicted_m"], row["final_measured_m"])]
    shares = [{"path": q, "predicted": f["paths"][q]["saturated_fraction"],
               "measured": _metrics_of(results, scenario, "IntegralController", q)["saturated_fraction"]}
              for q in results["paths"] if q in f["paths"] and _metrics_of(results, scenario, "IntegralController", q)]
    rest = []
    for q in results["paths"]:
        mq = _metrics_of(results, scenario, "IntegralController", q)
        if q == path or q not in f["paths"] or not mq:
            continue
        rest.append({"path": q, "rms_predicted_m": f["paths"][q]["settled_rms_error_m"],
                     "rms_measured_m": mq["settled_rms_error_m"],
                     "max_predicted_m": f["paths"][q]["settled_max_error_m"],
                     "max_measured_m": mq["settled_max_error_m"], "reflection_of": f["paths"][q].get("reflection_of")})
        pairs += [(rest[-1]["rms_predicted_m"], rest[-1]["rms_measured_m"]),
                  (rest[-1]["max_predicted_m"], rest[-1]["max_measured_m"])]
    deviation = _agreement(pairs)
    groups = []          # a reflected path shares its twin's prediction: one entry for both
    for r in rest:
        twin = next((g for g in groups if r["reflection_of"] in g["paths"]), None)
        if twin is None:
            groups.append({"paths": [r["path"]], "rms_predicted_m": r["rms_predicted_m"],
                           "max_predicted_m": r["max_predicted_m"], "max_measured_m": [r["max_measured_m"]]})
        else:
            twin["paths"].append(r["path"])
            twin["max_measured_m"].append(r["max_measured_m"])
    for g in groups:
        g["reflected"] = len(g["paths"]) > 1
    wheel_off = abs(row["outer_predicted_m_s"] - row["outer_measured_m_s"])
    turned_off = abs(row["turned_predicted"] - row["turned_measured"])
    share_off = max(abs(r["predicted"] - r["measured"]) for r in shares)
    half = f.get("half_noise")
    if half is not None and half.get("path") == path:
        half = {**half, "outer_m_s": half[key]}
    else:
        half = None
    return {**row, "paths": shares, "rest": rest, "rest_groups": groups, "chains": f.get("chains"),
            "half": half, "deviation": deviation, "wheel_off_m_s": wheel_off,
            "share_off": share_off, "turned_off": turned_off,
            "agree": deviation is not None and deviation <= DRIFT_AGREE and wheel_off <= DRIFT_WHEEL_AGREE
            and turned_off <= DRIFT_TURN_AGREE and share_off <= SHARE_AGREE,
            "tolerance": DRIFT_AGREE, "wheel_tolerance_m_s": DRIFT_WHEEL_AGREE, "turned_tolerance": DRIFT_TURN_AGREE,
            "share_tolerance": SHARE_AGREE}


#: The noise_drift model against the runs, stated before the comparison: growth, final, settled RMS and largest
#: errors within this fraction; the outer wheel's settled mean within DRIFT_WHEEL_AGREE m/s; the heading's turning
#: within DRIFT_TURN_AGREE of the path's; the shares of the steps at the limit within SHARE_AGREE (absolute).
DRIFT_AGREE = 0.2
DRIFT_WHEEL_AGREE = 1.5e-3
DRIFT_TURN_AGREE = 0.005


#: A lap that ends with the error outside the tube by at most this fraction of the tube is a near tie with one that ends
#: inside it.
NEAR_TIE = 0.1


def _tube_at_the_end(results, scenario, f, drift_path):
    """The integral controller on the paths it does not drift on, where its error is a lag that shrinks as the lap
    ends: each path's final error against the tube, and whether those outside are a near tie (within NEAR_TIE)."""
    if not f:
        return None
    tube, rows = results["settings"]["tube_m"], []
    for p in results["paths"]:
        case = next(iter(cases_for(results, scenario, "IntegralController", p)), None)
        if p == drift_path or case is None or case["status"] != "complete":
            continue
        m = case["metrics"]
        rows.append({"path": p, "final_error_m": m["final_error_m"], "tube_time_s": m["tube_time_s"],
                     "lap_end_s": case["stop_time"], "over_tube": m["final_error_m"] / tube - 1.0})
    entered = [r for r in rows if r["tube_time_s"] is not None]
    outside = [r for r in rows if r["tube_time_s"] is None]
    if not entered or not outside:
        return None
    return {"entered": entered, "outside": outside, "near_tie": all(r["over_tube"] <= NEAR_TIE for r in outside),
            "seeds": TUBE_END_SEEDS, "near_limit_sigmas": NEAR_LIMIT_SIGMAS}


#: The seeds tests/test_mechanisms_noise.py runs the integral controller with on paths II and III (beside seed 1).
TUBE_END_SEEDS = (2, 3)
#: The seeds tests/test_mechanisms_noise23.py runs the integral controller with on the reflected paths (beside seed 1).
REFLECTION_SEEDS = tuple(range(2, 9))


def _reflected_pair(results, scenario, facts, tube_end):
    """The two paths whose laps end near the tube, when one is the other reflected in y = x and the noise's law is
    symmetric under the reflection (``rover_cosim.mechanisms.noise_paths``): their errors then have one distribution,
    and differ by the noise's realisation.  Their settled RMS errors' relative difference and final errors' ratio."""
    f = facts.get("noise_paths")
    rows = tube_end["entered"] + tube_end["outside"]
    if not f or not f["symmetric_noise"] or len(rows) != 2:
        return None
    pair = next((q for q in f["reflected"] if sorted(q["paths"]) == sorted(r["path"] for r in rows)), None)
    if pair is None:
        return None
    rms = [_metrics_of(results, scenario, "IntegralController", p)["settled_rms_error_m"] for p in pair["paths"]]
    finals = [r["final_error_m"] for r in rows]
    return {"path_a": pair["paths"][0], "path_b": pair["paths"][1], "tolerance_m": f["tolerance_m"],
            "first_seed": REFLECTION_SEEDS[0], "last_seed": REFLECTION_SEEDS[-1],
            "rms": [{"path": p, "rms_m": x} for p, x in zip(pair["paths"], rms)],
            "rms_difference": max(rms) / min(rms) - 1.0, "final_ratio": max(finals) / min(finals)}


#: Runs of the sliding mode's law without its surfaces' integrals agree with the prediction within this
#: (tests/test_mechanisms_noise23.py: seen 5 % with the limit, 1 % without, seed 1).
SLIDING_FREE_AGREE = 0.1


def _sliding_without_integrals(facts, circle):
    """The sliding mode on the circle with its surfaces' integrals removed (s = sigma,
    ``rover_cosim.mechanisms.noise_paths.without_surface_integrals``): the mean error and RMS error the clip's mean
    then leaves, against the law's own prediction, and the linear loop's error with the limit out of reach."""
    f = (facts.get("noise_paths") or {}).get("sliding_without_integrals")
    if not f or f["path"] != circle["path"] or "SlidingModeController" not in circle["by"]:
        return None
    own = circle["by"]["SlidingModeController"][circle["path"]]["rms_m"]
    return {**f, "ratio": f["clipped"]["rms_m"] / own, "tolerance": SLIDING_FREE_AGREE,
            "raised_v_max_m_s": RAISED_V_MAX}
#: One run's settled RMS error under pose noise "agrees" with its prediction within this: one seed is one sample
#: of the noise: the settled RMS of Kanayama on path I was 12 % below, 2 % above, 16 % above, 8 % below and 1 % below
#: the prediction for seeds 1 to 5 (the spread S1 of rover_cosim.mechanisms.noise_laws estimates half that).  The
#: mean square over NOISE_SEEDS seeds must agree within AGREE (tests/test_mechanisms_noise.py).
NOISE_AGREE = 0.2
#: How many seeds tests/test_mechanisms_noise.py averages over (seed 1, the benchmark's, and the next ones).
NOISE_SEEDS = 4
#: A predicted share of the steps at the limit "agrees" with the measured one within this, in absolute terms.
SHARE_AGREE = 0.015
#: The wheel limit, m/s, tests/test_mechanisms_noise.py raises v_max to in plant and controller (out of the jitter's reach).
RAISED_V_MAX = 1.0
#: The order the noise sentences name the laws in.
NOISE_LAWS = ("KanayamaController", "PIDController", "SlidingModeController")


def _noise_laws(results, scenario, facts):
    """Pose noise through Kanayama's, the PID's and the sliding mode's loops
    (``rover_cosim.mechanisms.noise_laws``): per controller and path the settled RMS error predicted (the linear
    loop's alone, and with the clip's mean) against the measured one, the share of the steps at the limit predicted
    and measured; the circle (path I), where the outer wheel is within the jitter of v_max all lap, against the
    other paths."""
    f = facts.get("noise_laws")
    controllers = [c for c in NOISE_LAWS if c in (f or {}) and c in results["controllers"]]
    if not controllers:
        return None
    rows, pairs, shares = [], [], []
    for c in controllers:
        per_path = []
        for p in results["paths"]:
            pred, m = f[c].get(p), _metrics_of(results, scenario, c, p)
            if pred is None or m is None or m["settled_rms_error_m"] is None:
                return None
            per_path.append({"path": p, **pred, "measured_m": m["settled_rms_error_m"],
                             "measured_saturated": m["saturated_fraction"],
                             "deviation": m["settled_rms_error_m"] / pred["rms_m"] - 1.0})
            pairs.append((pred["rms_m"], m["settled_rms_error_m"]))
            shares.append(abs(pred["saturated_fraction"] - (m["saturated_fraction"] or 0.0)))
        rows.append({"controller": c, "paths": per_path})
    circle = next((p for p in results["paths"] if all(
        f[c][p]["near_limit_fraction"] == 1.0 for c in controllers)), None)
    others = [p for p in results["paths"] if p != circle]
    dev = _agreement(pairs)
    out = {"rows": rows, "deviation": dev, "agree": dev is not None and dev <= NOISE_AGREE,
           "share_deviation": max(shares), "share_agree": max(shares) <= SHARE_AGREE, "tolerance": NOISE_AGREE,
           "seeds": NOISE_SEEDS, "seeds_tolerance": AGREE, "raised_v_max_m_s": RAISED_V_MAX,
           "first": next((r["controller"] for r in results["rankings"].get(scenario, [])), None), "share_tolerance": SHARE_AGREE, "circle": None}
    if circle is None or not others:
        return out
    by = {r["controller"]: {q["path"]: q for q in r["paths"]} for r in rows}
    first = by[controllers[0]][circle]
    worse = []
    for c in controllers:
        here, there = by[c][circle], [by[c][p] for p in others]
        worse.append({"controller": c, "predicted_ratio": here["rms_m"] / max(q["rms_m"] for q in there),
                      "measured_ratio": here["measured_m"] / max(q["measured_m"] for q in there),
                      "noise_ratio": here["noise_rms_m"] / max(q["noise_rms_m"] for q in there)})
    out["circle"] = {
        "path": circle, "others": others, "margin_m_s": first["margin_m_s"],
        "near_limit_sigmas": first["near_limit_sigmas"],
        "noise_last": max(controllers, key=lambda c: by[c][circle]["noise_rms_m"]),
        "jitters": [{"controller": c, "jitter_m_s": by[c][circle]["jitter_m_s"]} for c in controllers],
        "near_limit": [{"path": p, "fraction": by[controllers[0]][p]["near_limit_fraction"]} for p in others],
        "ratios": worse, "integrals_free": "SlidingModeController" in by
        and by["SlidingModeController"][circle]["offset_rms_m"] < 0.01 * by["SlidingModeController"][circle]["rms_m"],
        "most_saturated": max(controllers, key=lambda c: by[c][circle]["measured_saturated"] or 0.0),
        "by": by, "seed_ratios": None}
    if SEED_RATIO_PATH in others:
        out["circle"]["seed_ratios"] = {
            "path": SEED_RATIO_PATH, "tolerance": SEED_RATIO_AGREE, "gap_low": SEED_RATIO_GAP[0],
            "gap_high": SEED_RATIO_GAP[1],
            "agreeing": [c for c in controllers if c in SEED_RATIO_AGREEING],
            "apart": [c for c in controllers if c not in SEED_RATIO_AGREEING]}
    return out


#: The integral controller's lap under pose noise with the wheel limit out of reach spends its free prediction
#: (rover_cosim.mechanisms.efforts.integral_noise_effort) within this (tests/test_mechanisms_efforts.py: seen 2.1 %
#: on path I, 0.1 % on path II).
EFFORT_FREE_AGREE = 0.03
#: With the limit, its lap's effort is rover_cosim.mechanisms.efforts.integral_noise_effort_along at the run's own
#: |c|, times 1 - (share of steps at the limit)/2, within this on the paths EFFORT_LAG_PATHS
#: (tests/test_mechanisms_efforts.py: seen -0.5 % on I, +0.3 % on II).
EFFORT_LAG_AGREE = 0.02
EFFORT_LAG_PATHS = ("I", "II")


def _efforts(results, scenario, facts):
    """The wheel effort predicted (``mechanisms["efforts"]``, rover_cosim.mechanisms.efforts) against the runs', per
    controller and path, in scenarios offset and noise; None without the facts or a run.

    ``deviation`` is the largest relative difference of the predictions that claim the measured effort (offset:
    every controller; noise: the clipping laws with the clip), ``agree`` whether it is within AGREE; ``least``,
    ``most`` the controllers the predictions summed over the paths put first and last (``same_ends``: as the runs
    do).  Under noise the integral controller's prediction has its wheel states free: ``below`` is how much less
    each run spends."""
    f = (facts.get("efforts") or {}).get(scenario)
    if not f:
        return None
    rows, pairs = [], []
    for c in results["controllers"]:
        if c not in f:
            continue
        per = []
        for p in results["paths"]:
            pred, m = f[c].get(p), _metrics_of(results, scenario, c, p)
            if pred is None or m is None:
                return None
            row = {"path": p, **pred, "measured_m2_s3": m["effort_m2_s3"], "saturated": m["saturated_fraction"]}
            if "effort_m2_s3" in pred:
                pairs.append((pred["effort_m2_s3"], m["effort_m2_s3"]))
                row["deviation"] = m["effort_m2_s3"] / pred["effort_m2_s3"] - 1.0
            if "steering_m2_s3" in pred:
                row["steering_share"] = pred["steering_m2_s3"] / pred["effort_m2_s3"]
                row["free_ratio"] = pred["free_effort_m2_s3"] / m["effort_m2_s3"]
            if "unclipped_m2_s3" in pred:
                row["below"] = 1.0 - m["effort_m2_s3"] / pred["unclipped_m2_s3"]
                row["clip_cut"] = 1.0 - pred.get("effort_m2_s3", pred["unclipped_m2_s3"]) / pred["unclipped_m2_s3"]
            per.append(row)
        rows.append({"controller": c, "paths": per, "law": MECHANISM_LAWS[c][0],
                     "predicted_m2_s3": sum(q.get("effort_m2_s3", q.get("unclipped_m2_s3")) for q in per),
                     "measured_m2_s3": sum(q["measured_m2_s3"] for q in per)})
    if len(rows) < 2:
        return None
    dev = _agreement(pairs)
    by = {r["controller"]: r for r in rows}
    least = min(rows, key=lambda r: r["predicted_m2_s3"])["controller"]
    most = max(rows, key=lambda r: r["predicted_m2_s3"])["controller"]
    ends = (min(rows, key=lambda r: r["measured_m2_s3"])["controller"],
            max(rows, key=lambda r: r["measured_m2_s3"])["controller"])
    out = {"rows": rows, "clipping": [r for r in rows if r["law"] != "integral"],
           "integral": by.get("IntegralController"),
           "deviation": dev, "agree": dev is not None and dev <= AGREE, "least": least, "most": most,
           "same_ends": (least, most) == ends, "free_tolerance": EFFORT_FREE_AGREE, "lag_tolerance": EFFORT_LAG_AGREE,
           "lag_paths": EFFORT_LAG_PATHS,
           "most_cut": max((r for r in rows if r["law"] != "integral" and "clip_cut" in r["paths"][0]),
                           key=lambda r: max(q["clip_cut"] for q in r["paths"]), default=None)}
    jitters = {r["controller"]: max(q.get("jitter_m_s") or 0.0 for q in r["paths"]) for r in out["clipping"]}
    out["most_cut_jitter_largest"] = bool(out["most_cut"] and jitters) and max(jitters, key=jitters.get) == \
        out["most_cut"]["controller"]
    if out["integral"] and scenario == "noise":
        case = next(iter(cases_for(results, scenario, "IntegralController")))
        out["omega_n_h"] = (facts.get("integral_steering") or {}).get("omega_n", 0.0) * case["step"]
    return out


#: tests/test_mechanisms_noise23.py runs the laws over seeds 1 to NOISE_SEEDS on path I and on this path: the ratio of
#: their settled RMS errors (each the root mean square over the seeds) against the predicted ratio.
SEED_RATIO_PATH = "II"
#: The laws whose ratio over the seeds, and path-II error, agree with the prediction within SEED_RATIO_AGREE (seen:
#: Kanayama's ratio 1.5 % below, its path-II error 1.5 % above; the PID's, with an increment dropped while both wheels
#: are beyond the limit counted once (eq. B1 of rover_cosim.mechanisms.noise_laws), 0.8 % above and 0.6 % below).
SEED_RATIO_AGREEING = ("KanayamaController", "PIDController", "SlidingModeController")
SEED_RATIO_AGREE = 0.05
#: For any other law the measured ratio over the seeds would have to lie above the predicted by this range (the PID's
#: did, +12.6 %, its path-II error 14 % below, while the model counted those increments twice), a gap the model leaves.
SEED_RATIO_GAP = (0.05, 0.2)


def _bias_balance(results, scenario, facts):
    """Under the heading bias: each law's balance (the offset of its heading term), and how well that and the
    position bias predict the settled errors."""
    bias = facts.get("bias")
    offsets = facts.get("bias_offsets") or {}
    if not bias:
        return None
    pairs = []
    for controller, by_path in bias.items():
        for path, predicted in by_path.items():
            m = _metrics_of(results, scenario, controller, path)
            pairs.append((predicted, m["settled_rms_error_m"] if m else None))
    dev = _agreement(pairs)
    s = scenario_entry(results, scenario)["sensor"] or {}
    if dev is None or not s.get("bias_theta"):
        return None
    last = results["rankings"][scenario][-1]["controller"]
    balanced = [{"controller": c, **offsets.get(c, {})} for c in results["controllers"]
                if c in MECHANISM_LAWS and c in bias and (c == "PIDController" or c in offsets)]
    return {"last": last if last in bias else None, "bias_theta_rad": s["bias_theta"], "deviation": dev,
            "agree": dev <= AGREE, "balanced": balanced, "bias_x_m": s.get("bias_x"),
            "start": _bias_start(results, scenario, facts.get("bias_start")),
            "tube": _bias_tube(results, scenario, facts.get("bias_start")) if dev <= AGREE else None}


def _bias_start(results, scenario, facts):
    """The integral controller's effort under the bias against its steering loop's answer to the step at t0
    (``mechanisms["bias_start"]``), per path: ``agree`` where no command reached the limit and the two are within
    AGREE; the paths where the swing met the limit, with how far below the prediction they are."""
    if not facts or "IntegralController" not in results["controllers"]:
        return None
    rows = []
    for path in results["paths"]:
        f, m = facts.get(path), _metrics_of(results, scenario, "IntegralController", path)
        if not f or "effort_m2_s3" not in f or m is None:
            return None
        rows.append({"path": path, "predicted_m2_s3": f["effort_m2_s3"], "measured_m2_s3": m["effort_m2_s3"],
                     "delta_0_rad": f["delta_0_rad"], "field_turn_rad": f["bias_theta_rad"] - f["delta_0_rad"],
                     "heading_deg": math.degrees(f["heading_rad"]), "swing_m_s": f["swing_m_s"],
                     "margin_m_s": f["margin_m_s"], "swing_ratio": f["swing_m_s"] / f["margin_m_s"],
                     "saturated": m["saturated_fraction"], "max_command_m_s": m["max_command_m_s"],
                     "v_max_m_s": f["v_max_m_s"], "below": 1.0 - m["effort_m2_s3"] / f["effort_m2_s3"]})
    free = [r for r in rows if not r["saturated"]]
    dev = _agreement([(r["predicted_m2_s3"], r["measured_m2_s3"]) for r in free])
    clamped = [r for r in rows if r["saturated"]]
    turned = [r for r in rows if r["field_turn_rad"] > ROUND_OFF_M]
    summed = {c: sum((_metrics_of(results, scenario, c, p) or {}).get("effort_m2_s3") or 0.0 for p in results["paths"])
              for c in results["controllers"]}
    return {"rows": rows, "free": free, "clamped": clamped, "deviation": dev,
            "agree": dev is not None and dev <= AGREE and all(r["below"] > 0 for r in clamped),
            "omega_n": facts[results["paths"][0]]["omega_n"], "turned": turned,
            "along": [r for r in rows if r not in turned], "most": max(summed, key=summed.get) == "IntegralController",
            "clamped_saturated": max((r["saturated"] for r in clamped), default=None)}


def _bias_tube(results, scenario, facts):
    """Each law's time into the tube under the bias against the last time its quasi-static true error is outside
    it (``mechanisms["bias_start"][path]["tube_exit_s"]``; a lap that ends outside is *never*), and the sliding
    mode's outside sector; None unless every one agrees (both never, or within AGREE)."""
    if not facts:
        return None
    rows, pairs = [], []
    for c in results["controllers"]:
        for path in results["paths"]:
            f, m = (facts.get(path) or {}).get("tube_exit_s", {}), _metrics_of(results, scenario, c, path)
            if c not in f or m is None:
                continue
            case = next(iter(cases_for(results, scenario, c, path)))
            predicted = f[c]
            if predicted is not None and predicted >= case["stop_time"] - 10 * case["step"] - 1e-9:
                predicted = "never"
            measured = "never" if m["tube_time_s"] is None else m["tube_time_s"]
            if (predicted == "never") != (measured == "never"):
                return None
            if predicted not in ("never", None) and measured:
                pairs.append((predicted, measured))
            elif (predicted is None) != (not measured):
                return None
            rows.append({"controller": c, "path": path, "predicted_s": predicted, "measured_s": measured})
    dev = _agreement(pairs)
    if dev is None or dev > AGREE:
        return None
    f = facts[results["paths"][0]]
    sliding = [r for r in rows if r["controller"] == "SlidingModeController"]
    others = [{"controller": c, "rows": [r for r in rows if r["controller"] == c]} for c in results["controllers"]
              if c != "SlidingModeController" and any(r["controller"] == c and r["measured_s"] for r in rows)]
    return {"deviation": dev, "sliding": sliding if sliding else None,
            "sliding_offset_m": f.get("sliding_mode_offset_m"),
            "outside_deg": math.degrees(f["sliding_mode_outside_rad"]) if "sliding_mode_outside_rad" in f else None,
            "others": others}


def _mismatch(results, scenario, facts):
    """Under the actuator mismatch: the integral controller's steady error predicted and measured, per path; the
    other laws' (:func:`_mismatch_laws`)."""
    f = facts.get("integral_mismatch")
    if not f:
        return None
    pairs = [(pred, (_metrics_of(results, scenario, "IntegralController", p) or {}).get("settled_rms_error_m"))
             for p, pred in f.items()]
    dev = _agreement(pairs)
    if dev is None:
        return None
    return {"integral_last": results["rankings"][scenario][-1]["controller"] == "IntegralController",
            "deviation": dev, "agree": dev <= AGREE,
            "paths": [{"path": p, "predicted_m": pred, "measured_m": meas} for p, (pred, meas) in zip(f, pairs)],
            "laws": _mismatch_laws(results, scenario, facts), "tube": _mismatch_tube(results, scenario, facts)}


#: A predicted time into the tube "agrees" with the run's within this many seconds (stated in the sentence).
TUBE_AGREE_S = 0.05


def _mismatch_tube(results, scenario, facts):
    """When each mismatch run last leaves the tube, from the same solutions as its settled error
    (:mod:`rover_cosim.mechanisms.mismatch_tube`): the runs that leave it after t0 (predicted and measured times,
    their largest errors over the lap) and the others' largest errors, predicted and measured; ``agree`` when every
    time is within :data:`TUBE_AGREE_S` and every largest error within :data:`AGREE` (round-off aside)."""
    f = facts.get("mismatch_tube")
    if not f:
        return None
    late, inside, seconds, pairs = [], [], [], []
    for controller, paths in f["by_controller"].items():
        for path, pred in paths.items():
            m = _metrics_of(results, scenario, controller, path)
            if m is None:
                return None
            row = {"controller": controller, "path": path, "predicted_s": pred["tube_time_s"],
                   "measured_s": m["tube_time_s"], "predicted_max_m": pred["max_error_m"],
                   "measured_max_m": m["max_error_m"]}
            if (pred["tube_time_s"] is None) != (m["tube_time_s"] is None):
                seconds.append(math.inf)
            elif pred["tube_time_s"] is not None:
                seconds.append(abs(pred["tube_time_s"] - m["tube_time_s"]))
            if not (pred["max_error_m"] < ROUND_OFF_M and m["max_error_m"] < ROUND_OFF_M):
                pairs.append((pred["max_error_m"], m["max_error_m"]))
            (late if pred["tube_time_s"] or m["tube_time_s"] else inside).append(row)
    dev = _agreement(pairs)
    off = max(seconds, default=0.0)
    # where a late run's error peaks: after which track's reversal, and the turn-rate disturbance there against the
    # other track's reversals' (mismatch_tube.reversal_disturbances)
    for row in late:
        at = f["by_controller"][row["controller"]][row["path"]]["max_at_s"]
        reversals = f.get("reversals", {}).get(row["path"], [])
        before = [r for r in reversals if r["t_s"] <= at]
        if before:
            last = before[-1]
            other = [abs(r["rad_s"]) for r in reversals if r["side"] != last["side"]]
            row["after_reversal"] = {"side": last["side"], "t_s": last["t_s"], "max_at_s": at,
                                     "rad_s": abs(last["rad_s"]), "other_rad_s": max(other) if other else None}
    # paths whose reversals are another's with the tracks swapped (at the same times)
    revs = f.get("reversals", {})
    mirrored = next(({"of": p, "path": q} for p in revs for q in revs if p < q and revs[p] and len(revs[p]) == len(revs[q]) and all(
        abs(a["t_s"] - b["t_s"]) < 1e-6 and a["side"] != b["side"] for a, b in zip(revs[p], revs[q]))), None)
    sides = {r["after_reversal"]["side"] for r in late if "after_reversal" in r}
    same_side = len(sides) == 1 and all("after_reversal" in r and r["after_reversal"]["other_rad_s"] is not None
                                        and r["after_reversal"]["rad_s"] > r["after_reversal"]["other_rad_s"]
                                        for r in late)
    # the runs that stay inside all lap: the largest of each controller's errors, predicted beside measured
    worst = {}
    for row in inside:
        if row["controller"] not in worst or row["measured_max_m"] > worst[row["controller"]]["measured_max_m"]:
            worst[row["controller"]] = row
    return {"tube_m": f["tube_m"], "late": late, "inside": sorted(worst.values(), key=lambda r: -r["measured_max_m"]),
            "seconds_off": off, "deviation": dev, "within_s": TUBE_AGREE_S,
            "after_side": sides.pop() if same_side else None, "mirrored": mirrored,
            "agree": dev is not None and dev <= AGREE and off <= TUBE_AGREE_S}


def _mismatch_laws(results, scenario, facts):
    """Kanayama, the PID and sliding mode on the mismatched plant (``mismatch_laws``): each one's settled RMS error
    predicted and measured on its worst path, how close on every path (round-off runs aside); where the
    disturbance is constant (the paths on which every integrating law leaves round-off) what Kanayama keeps and
    what the integrating laws would keep without their integrators; and, on each integrating law's worst path,
    the part the turn rate leaves and the largest heading error."""
    f = facts.get("mismatch_laws")
    if not f:
        return None
    by = f["by_controller"]
    rows = []
    for controller, paths in by.items():
        for path, entry in paths.items():
            m = _metrics_of(results, scenario, controller, path)
            rows.append((controller, path, entry["full"]["rms_m"], m["settled_rms_error_m"] if m else None))
    if any(meas is None for *_, meas in rows):
        return None
    modelled = [r for r in rows if not (r[2] < ROUND_OFF_M and r[3] < ROUND_OFF_M)]
    dev = _agreement([(pred, meas) for *_, pred, meas in modelled])
    worst = {}
    for controller, path, pred, meas in rows:
        if controller not in worst or meas > worst[controller]["measured_m"]:
            worst[controller] = {"controller": controller, "path": path, "predicted_m": pred, "measured_m": meas}
    integrating = [c for c, paths in by.items() if any("without_integral" in e for e in paths.values())]
    constant = [p for p in results["paths"] if integrating and all(
        p in by[c] and _settled(results, scenario, c, p) < ROUND_OFF_M for c in integrating)]
    out = {"deviation": dev, "agree": dev is not None and dev <= AGREE, "coefficients": f["coefficients"],
           "worst": sorted(worst.values(), key=lambda w: -w["measured_m"]), "constant": None, "integrating": [],
           "sliding_heading": f.get("sliding_heading"), "ratio": None}
    if constant and "KanayamaController" in by:
        p = constant[0]
        out["constant"] = {"path": p, "kanayama_m": _settled(results, scenario, "KanayamaController", p),
                           "without": [{"controller": c, "m": by[c][p]["without_integral"]["rms_m"]}
                                       for c in integrating]}
    for c in integrating:
        path = worst[c]["path"]
        e = by[c][path]
        out["integrating"].append({"controller": c, "path": path, "measured_m": worst[c]["measured_m"],
                                   "turn_only_m": e["turn_only"]["rms_m"], "speed_only_m": e["speed_only"]["rms_m"],
                                   "max_heading_rad": e["full"]["max_heading_rad"]})
    if "PIDController" in worst and "SlidingModeController" in worst:
        out["ratio"] = worst["PIDController"]["measured_m"] / worst["SlidingModeController"]["measured_m"]
    return out


def _tight(results, scenario, facts):
    """With the tight wheel limit: per circle path, the integral controller's speed against v_max − b|ω_r|/2 and
    the share of the path's turning each controller turns through (only where they agree within AGREE)."""
    f = (facts.get("integral_tight") or {}).get("paths") or {}
    out = []
    for path, t in f.items():
        m = _metrics_of(results, scenario, "IntegralController", path)
        if m is None or m["settled_mean_speed_m_s"] is None:
            continue
        dev = abs(m["settled_mean_speed_m_s"] / t["speed_m_s"] - 1)
        turned = {c: mc["turned_rad"] / mc["path_turned_rad"] for c in results["controllers"]
                  if (mc := _metrics_of(results, scenario, c, path)) is not None and mc["path_turned_rad"]}
        others = [c for c in results["controllers"] if c != "IntegralController" and c in turned]
        if dev > AGREE or not others:
            continue
        out.append({"path": path, "speed_m_s": m["settled_mean_speed_m_s"], "predicted_m_s": t["speed_m_s"],
                    "deviation": dev, "integral_turned": turned["IntegralController"],
                    "others_turned": [{"controller": c, "fraction": turned[c]} for c in others],
                    "clipping": _tight_clipping(results, scenario, (facts.get("tight_laws") or {}).get(path), path),
                    "clamped": _tight_clamped(m, ((facts.get("tight_integral") or {}).get("circles") or {}).get(path))})
    stretched = _tight_stretches(results, scenario, facts.get("tight_paths") or {})
    if stretched:
        stretched["efforts"] = _tight_efforts(results, scenario, (facts.get("tight_integral") or {}).get("efforts"))
    return {"paths": out, "stretched": stretched} if out or stretched else None


def _tight_clamped(m, f):
    """The integral controller's lap with its outer wheel state clamped (``mechanisms["tight_integral"]``, K1-K3)
    against its run ``m`` on a circle path: the settled RMS and largest error, the share of the path's turning, the
    effort (``agree``, ``effort_agree`` within AGREE); the reduced model (K1) and the steady state (K2).  None without
    facts."""
    if not f or not m["path_turned_rad"]:
        return None
    model = f["model"]
    pairs = [(model["settled_rms_error_m"], m["settled_rms_error_m"]),
             (model["settled_max_error_m"], m["settled_max_error_m"]),
             (model["turned_fraction"], m["turned_rad"] / m["path_turned_rad"])]
    dev = _agreement(pairs)
    if dev is None or not m["effort_m2_s3"]:
        return None
    reduced = _agreement([(f["reduced"]["settled_rms_error_m"], m["settled_rms_error_m"]),
                          (f["reduced"]["settled_max_error_m"], m["settled_max_error_m"])])
    return {**model, "measured_rms_m": m["settled_rms_error_m"], "measured_max_m": m["settled_max_error_m"],
            "measured_turned": m["turned_rad"] / m["path_turned_rad"], "measured_effort_m2_s3": m["effort_m2_s3"],
            "deviation": dev, "agree": dev <= AGREE and model["outer_clamped"], "circle": f["circle"],
            "reduced": f["reduced"], "reduced_deviation": reduced,
            "reduced_agree": reduced is not None and reduced <= AGREE, "k_p": f["k_p"],
            "missed": 1.0 - model["turned_fraction"],
            "growing": model["final_error_m"] >= model["settled_max_error_m"] and m["settled_growth_m_s"] > 0,
            "effort_deviation": abs(m["effort_m2_s3"] / model["effort_m2_s3"] - 1.0),
            "effort_agree": abs(m["effort_m2_s3"] / model["effort_m2_s3"] - 1.0) <= AGREE and model["outer_clamped"],
            "continuous_deviation": abs(m["effort_m2_s3"] / model["continuous_start_effort_m2_s3"] - 1.0)}


def _tight_efforts(results, scenario, facts):
    """The efforts on the stretched paths (``mechanisms["tight_integral"]["efforts"]``, first such path): the path's
    own (E1) and each law's continuous command with the wheels clipped (K4) against the runs, least first (``agree``
    within AGREE).  None without facts."""
    paths = [p for p in results["paths"] if facts and p in facts]
    if not paths:
        return None
    f = facts[paths[0]]
    rows = [{"controller": c, "predicted_m2_s3": e, "measured_m2_s3": m["effort_m2_s3"]}
            for c in results["controllers"] if (e := f["by_controller"].get(c)) is not None
            and (m := _metrics_of(results, scenario, c, paths[0])) is not None]
    dev = _agreement([(r["predicted_m2_s3"], r["measured_m2_s3"]) for r in rows])
    if dev is None:
        return None
    rows.sort(key=lambda r: r["measured_m2_s3"])
    return {"path": paths[0], "path_m2_s3": f["path_m2_s3"], "rows": rows, "deviation": dev, "agree": dev <= AGREE,
            "above_path": all(r["predicted_m2_s3"] > f["path_m2_s3"] for r in rows)}


#: Two paths' numbers are "the same" (a path and its mirror image) within this relative difference.
MIRRORED = 1e-6
#: The numbers of a lap the continuous model with the wheels clipped is set against on the stretched paths.
STRETCH_METRICS = ("settled_max_error_m", "settled_rms_error_m", "tube_time_s", "saturated_fraction")


def _tight_stretches(results, scenario, facts):
    """The paths that need more than v_max on stretches only (``mechanisms["tight_paths"]``, first such path):
    the stretches, the integral controller's lost distance (P1) and catch-up (P2) against its run, each law's time
    driving straight and at the limit after a stretch (its continuous model with the wheels clipped), the share
    they make, the order, and the model's lap numbers against the runs' (``agree`` within AGREE).  None without
    facts or runs."""
    paths = [p for p in results["paths"] if p in facts]
    if not paths:
        return None
    first = facts[paths[0]]
    stretches, lap = first["stretches"], first["lap_s"]
    rows, pairs = [], []
    for c in results["controllers"]:
        f = first["by_controller"].get(c)
        measured = [_metrics_of(results, scenario, c, p) for p in paths]
        if f is None or any(m is None or any(m[k] is None for k in STRETCH_METRICS) for m in measured):
            continue
        m = measured[0]
        row = {"controller": c, **{f"predicted_{k}": f[k] for k in STRETCH_METRICS},
               **{f"measured_{k}": m[k] for k in STRETCH_METRICS},
               "straight_s": f["stretches"][0]["straight_s"], "limit_after_s": f["stretches"][0]["limit_after_s"],
               "e_theta_rad": f["stretches"][0]["e_theta_rad"],
               "straight_from_s": f["stretches"][0]["straight_from_s"],
               "tube_after_s": m["tube_time_s"] - stretches[-1]["end_s"],
               "parts_share": sum(s["end_s"] - s["start_s"] + x["limit_after_s"]
                                  for s, x in zip(stretches, f["stretches"])) / lap,
               "mirrored": all(abs(x[k] / m[k] - 1.0) <= MIRRORED for x in measured[1:] for k in STRETCH_METRICS
                               if m[k])}
        rows.append(row)
        pairs += [(f[k], m[k]) for k in STRETCH_METRICS]
        pairs.append((row["parts_share"], m["saturated_fraction"]))
    dev = _agreement(pairs)
    if dev is None:
        return None
    rows.sort(key=lambda r: r["measured_tube_time_s"])
    order = [r["controller"] for r in rows]
    same_order = all([r["controller"] for r in sorted(rows, key=lambda r: r[k])] == order
                     for k in ("measured_settled_max_error_m", "measured_settled_rms_error_m",
                               "measured_saturated_fraction", "straight_s"))
    integral = None
    f, m = first["by_controller"].get("IntegralController"), _metrics_of(results, scenario, "IntegralController",
                                                                         paths[0])
    repeats = len(stretches) == 1 or (len(stretches) == 2 and abs(stretches[1]["start_s"] - stretches[0]["start_s"]
                                                                   - lap / 2) < 1e-6)
    # P2 is solved after the first stretch; the lap's tube time follows the last: the same when they repeat
    if f and m and repeats and f.get("catch_up_s", {}).get("from_lost") is not None and m["tube_time_s"] is not None:
        lost, tube_after = stretches[0]["lost_m"], m["tube_time_s"] - stretches[-1]["end_s"]
        integral = {"lost_m": lost, "measured_m": m["settled_max_error_m"],
                    "e_theta_rad": f["stretches"][0]["e_theta_rad"],
                    "lost_deviation": abs(m["settled_max_error_m"] / lost - 1.0),
                    "catch_up_s": f["catch_up_s"]["from_lost"], "tube_after_s": tube_after,
                    "catch_up_deviation": abs(tube_after / f["catch_up_s"]["from_lost"] - 1.0)}
        integral["agree"] = max(integral["lost_deviation"], integral["catch_up_deviation"]) <= AGREE
    straight_rows = [r for r in rows if r["straight_s"] > 0]
    without = [{"controller": c, "zeroed": w["zeroed"], "e_theta_rad": w["e_theta_rad"], "error_m": w["error_m"],
                "straight_s": w["straight_s"], "lost_deviation": abs(w["error_m"] / stretches[0]["lost_m"] - 1.0)}
               for c in results["controllers"]
               if (w := first["by_controller"].get(c, {}).get("without_speed_terms")) is not None]
    return {"paths": paths, "first_path": paths[0], "mirror_paths": paths[1:], "first": stretches[0],
            "peak_excess_m_s": max(s["peak_excess_m_s"] for s in stretches),
            "straight_from_into_s": min(r["straight_from_s"] for r in straight_rows) - stretches[0]["start_s"]
            if straight_rows else None,
            "without_lost_deviation": max(w["lost_deviation"] for w in without) if without else None,
            "without_agree": bool(without) and max(w["lost_deviation"] for w in without) <= AGREE,
            "stretches": stretches, "lap_s": lap, "rows": rows, "deviation": dev, "agree": dev <= AGREE,
            "mirrored": len(paths) > 1 and all(r["mirrored"] for r in rows),
            "half_lap": len(stretches) == 2 and abs(stretches[1]["start_s"] - stretches[0]["start_s"] - lap / 2) < 1e-6
            and abs(abs(stretches[1]["path_turn_rad"]) - abs(stretches[0]["path_turn_rad"])) < 1e-6,
            "same_order": same_order, "straight_rows": straight_rows, "without": without,
            "integral": integral}


def _tight_clipping(results, scenario, laws, path):
    """The clipping laws' continuous model with the wheels clipped (``mechanisms["tight_laws"]``) against the runs on
    ``path``: turned share and settled mean speed (``agree`` within AGREE); the model without the speed terms; the
    sliding mode's straight run, reversal, and its effort against one reversal of both wheels.  None without facts."""
    if not laws:
        return None
    rows, pairs = [], []
    for c in results["controllers"]:
        f, m = laws.get(c), _metrics_of(results, scenario, c, path)
        if f is None or m is None or not m["path_turned_rad"] or m["settled_mean_speed_m_s"] is None:
            continue
        model = f["model"]
        row = {"controller": c, "predicted_turned": model["turned_fraction"],
               "measured_turned": m["turned_rad"] / m["path_turned_rad"],
               "predicted_speed_m_s": model["settled_mean_speed_m_s"],
               "measured_speed_m_s": m["settled_mean_speed_m_s"],
               "predicted_rms_m": model["settled_rms_error_m"], "measured_rms_m": m["settled_rms_error_m"]}
        rows.append(row)
        pairs += [(abs(row["predicted_turned"]), abs(row["measured_turned"])),
                  (abs(row["predicted_speed_m_s"]), abs(row["measured_speed_m_s"])),
                  (row["predicted_rms_m"], row["measured_rms_m"])]
    dev = _agreement(pairs)
    if dev is None:
        return None
    without = [{"controller": c, "zeroed": laws[c]["without_speed_terms"]["zeroed"],
                "turned": laws[c]["without_speed_terms"]["model"]["turned_fraction"]}
               for c in results["controllers"] if c in laws and "without_speed_terms" in laws[c]]
    sliding = None
    f, m = laws.get("SlidingModeController"), _metrics_of(results, scenario, "SlidingModeController", path)
    if f and m and f["model"]["both_clipped_s"] is not None and f["model"]["reversal_s"] is not None:
        effort_dev = abs(m["effort_m2_s3"] / f["reversal_effort_m2_s3"] - 1.0)
        sliding = {"both_clipped_s": f["model"]["both_clipped_s"], "reversal_s": f["model"]["reversal_s"],
                   "v_max_m_s": f["v_max_m_s"], "reversal_effort_m2_s3": f["reversal_effort_m2_s3"],
                   "effort_m2_s3": m["effort_m2_s3"], "rest_m2_s3": m["effort_m2_s3"] - f["reversal_effort_m2_s3"],
                   "one_step": effort_dev <= AGREE,
                   "step_s": next(iter(cases_for(results, scenario, "SlidingModeController", path)))["step"]}
    return {"rows": rows, "deviation": dev, "agree": dev <= AGREE, "without": without, "sliding": sliding}


def _step_stability(results, scenario, facts):
    """At a coarser step: the integral controller's steering loop against its stability bound (stable, or
    unstable with every path's run ending outside the tube), or None."""
    f = facts.get("integral_steering")
    s = scenario_entry(results, scenario)
    if not f or s["step"] is None or "IntegralController" not in results["controllers"]:
        return None
    entry = next((e for e in f["steps"] if e["step_s"] == s["step"]), None)
    if entry is None:
        return None
    out = {**f, **entry, "stable": entry["root_modulus"] < 1.0, "max_saturated": None,
           "hold": _step_hold_delay(results, scenario, facts)}
    if out["stable"]:
        return out
    m = [_metrics_of(results, scenario, "IntegralController", p) for p in results["paths"]]
    if any(x is None for x in m) or any(x["tube_time_s"] is not None for x in m):
        return None
    out["max_saturated"] = max(x["saturated_fraction"] for x in m)
    out["loss"] = _step_loss(results, scenario, facts, m)
    return out


def _step_loss(results, scenario, facts, metrics):
    """The unstable integral controller's lap against :mod:`rover_cosim.mechanisms.step_loss`: per path the parked
    robot's error (P1) against the settled errors, and the runs' share of the effort bound (P2); None without the
    facts.  ``deviation`` is the largest relative difference of the RMS and largest errors."""
    f = (facts.get("step_loss") or {}).get(scenario)
    if not f or any(p not in f for p in results["paths"]):
        return None
    rows = [{"path": p, **f[p], "rms_measured_m": m["settled_rms_error_m"], "max_measured_m": m["settled_max_error_m"],
             "mean_speed_m_s": m["settled_mean_speed_m_s"], "path_speed_m_s": m["settled_path_speed_m_s"],
             "effort_m2_s3": m["effort_m2_s3"], "bound_share": m["effort_m2_s3"] / f[p]["effort_bound_m2_s3"]}
            for p, m in zip(results["paths"], metrics)]
    dev = _agreement([(r["rms_m"], r["rms_measured_m"]) for r in rows] + [(r["max_m"], r["max_measured_m"])
                                                                          for r in rows])
    return {"rows": rows, "deviation": dev, "agree": dev is not None and dev <= PARKED_AGREE}


# -- the Rover 5 scenarios: motors, encoders, slip (issue 18) -------------------------------------------

def rover5_findings(results, scenario):
    """What a Rover 5 scenario's paragraph states beyond :func:`findings` (None for the other scenarios).

    The mechanisms are checked by tests/test_rover5.py: the holds where a track
    reverses (R2), the odometry's sample-and-hold lag, the slip's geometry; the
    held pose's share of steps at the limit (``held_pose``, :mod:`rover_cosim.mechanisms.held_pose`) by
    tests/test_mechanisms.py; with motors and odometry together, the odometry's lag added to the held track's
    error, its sawtooth on the motors' voltage and the holds it makes (``odometry_motors``,
    :mod:`rover_cosim.mechanisms.odometry_motors`) by tests/test_mechanisms_dynodo.py; on the motors, the retuned
    errors, the holds a lap and the longest holds from the loop with the tracks' stick-slip (``loop_holds``,
    :mod:`rover_cosim.mechanisms.retune_holds`) by tests/test_mechanisms_retune.py, and the efforts from the same
    loop's tracks (``hold_efforts``, :mod:`rover_cosim.mechanisms.hold_efforts`) by
    tests/test_mechanisms_hold_efforts.py; with motors and odometry, the longest holds of the loop from the lap's
    start (``longest_holds``, ``rover_cosim.mechanisms.odometry_holds.longest_hold``) by
    tests/test_mechanisms_dynodo_holds.py.
    """
    s = scenario_entry(results, scenario)
    if not _is_rover5(s):
        return None
    names = [x["name"] for x in results["scenarios"]]
    facts = results.get("rover5", {})
    paths = results["paths"]
    published = [c for c in results["controllers"] if c not in results.get("retuned", {})]
    odometry = s.get("sensor_fmu") == "OdometrySensor"
    motors = bool(s.get("plant"))
    chi = s["sets"].get("plant.chi", 1.0)
    # against the scenario it adds to
    against = "dynamic-odometry" if chi != 1.0 else "odometry" if motors and odometry else "nominal"
    done = [c for c in cases_for(results, scenario) if c["status"] == "complete"]
    f = {"against": against, "against_ratios": _ratios(results, scenario, against, published) if against in names
         else [], "unheld_paths": [], "holds": None, "voltage": None, "odometry_lag": None, "held_pose": None,
         "slip": None}
    if motors and done and chi == 1.0:
        f.update(_motor_facts(results, scenario, done, facts))
    if odometry and not motors and done:
        f["odometry_lag"] = _odometry_lag(results, scenario, facts, published)
    if odometry and done and chi == 1.0:
        f["held_pose"] = _held_pose(results, scenario)
    f["odometry_motors"] = _odometry_motors(results, scenario, done) if motors and odometry and done and \
        chi == 1.0 else None
    f["odometry_voltage"] = _odometry_voltage(results, done) if motors and odometry and done and chi == 1.0 else None
    f["odometry_currents"] = _odometry_currents(results, done, f["odometry_voltage"])
    if chi != 1.0 and done:
        f["slip"] = _slip(facts, paths, done, chi)
    f["slip_why"] = _slip_why(results, scenario, done, against) if chi != 1.0 and done and against in names else None
    retuned = [c for c in results.get("retuned", {}) if cases_for(results, scenario, c)]
    f["retuned_ratios"] = []
    for label in retuned:
        base = results["retuned"][label]["controller"]
        here, ref = _worst_settled(results, scenario, label), _worst_settled(results, scenario, base)
        if here is not None and ref:
            f["retuned_ratios"].append({"controller": base, "ratio": here / ref})
    f["speedup"] = _motor_speedup(results, f["retuned_ratios"]) if motors and not odometry and chi == 1.0 else None
    f["loop_holds"] = _retune_holds(results, scenario, f["retuned_ratios"]) if f["speedup"] else None
    f["currents"] = _peak_currents(results, scenario, done) if motors and not odometry and chi == 1.0 and done \
        else None
    rule = facts.get("rule", {})
    f["odometry_rule"] = rule if retuned and odometry and rule.get("omega_star_with_odometry_rad_s") is not None \
        else None
    f["odometry_rms"] = _odometry_rms(results, scenario, f) if odometry and chi == 1.0 and done else None
    f["longest_holds"] = _longest_holds(results, scenario) if motors and odometry and chi == 1.0 and done else None
    f["hold_efforts"] = _hold_efforts(results, scenario) if motors and not odometry and chi == 1.0 and done else None
    return f


#: The from-start loop's longest hold (rover_cosim.mechanisms.odometry_holds.longest_hold) "is" the run's within this,
#: s: two of the runs' 1 ms steps (a hold is counted in whole steps).
LONGEST_HOLD_TOL_S = 0.002


def _longest_holds(results, scenario):
    """The lap's longest hold with the odometry, from the loop run from the lap's start
    (``results["mechanisms"]["longest_holds"]``, :func:`rover_cosim.benchmark._longest_hold_facts`), against the runs'
    (the table's longest-hold column); None without those facts.

    * ``rows``: per controller label and modelled path, ``predicted_s``, ``measured_s``, ``agree`` (within
      :data:`LONGEST_HOLD_TOL_S`); ``agree``: all of them; ``shortest``, ``longest``: the rows with the shortest
      and the longest measured;
    * ``mirrors``: per controller whose runs' longest holds differ between paths (beyond the tolerance), the two
      paths' rows with the reversal (1-based, its time and track) that holds each's longest, ``alike``: how many
      reversals from the first hold the tracks as long on both, and ``other_s``: the other path's longest at the
      reversal that holds this path's longest.
    """
    facts = (results.get("mechanisms") or {}).get("longest_holds")
    if not facts:
        return None
    rows = []
    for label in results["controllers"]:
        for path, f in sorted(facts.get(label, {}).items()):
            measured = _motor(results, scenario, label, path, "longest_hold_s")
            if measured is None:
                continue
            where = f["reversal"]
            rows.append({"controller": label, "path": path, "predicted_s": f["longest_s"], "measured_s": measured,
                         "agree": abs(f["longest_s"] - measured) <= LONGEST_HOLD_TOL_S,
                         "reversal": None if where is None else where + 1, "reversal_index": where,
                         "at_s": None if where is None else f["reversals"][where]["t_s"],
                         "side": None if where is None else f["reversals"][where]["side"],
                         "per_reversal_s": f["per_reversal_s"]})
    if not rows:
        return None
    mirrors = []
    for label in results["controllers"]:
        mine = [r for r in rows if r["controller"] == label]
        if len(mine) < 2 or max(r["measured_s"] for r in mine) - min(r["measured_s"] for r in mine) <= \
                LONGEST_HOLD_TOL_S:
            continue
        a, b = mine[0], mine[1]
        alike = 0
        for x, y in zip(a["per_reversal_s"], b["per_reversal_s"]):
            if abs(x - y) > LONGEST_HOLD_TOL_S:
                break
            alike += 1
        pair = []
        for r, other in ((a, b), (b, a)):
            i = r["reversal"]
            pair.append({**r, "other_path": other["path"],
                         "other_s": None if i is None else other["per_reversal_s"][i - 1]})
        mirrors.append({"controller": label, "rows": pair, "alike": alike,
                        "alike_s": max(a["per_reversal_s"][:alike], default=None)})
    return {"rows": rows, "agree": all(r["agree"] for r in rows), "within_s": LONGEST_HOLD_TOL_S,
            "disagree": [r for r in rows if not r["agree"]],
            "exact": sum(1 for r in rows if abs(r["predicted_s"] - r["measured_s"]) < 1e-9),
            "shortest": min(rows, key=lambda r: r["measured_s"]), "longest": max(rows, key=lambda r: r["measured_s"]),
            "paths": sorted({r["path"] for r in rows}), "mirrors": mirrors}


#: The effort of the tracks in the loop with their stick-slip (rover_cosim.mechanisms.hold_efforts) "is" the run's
#: within this relative difference (the runs hold each command for a step; the loop's is continuous).
HOLD_EFFORT_AGREE = 0.1


def _hold_efforts(results, scenario):
    """The efforts on the motors against the loop with the tracks' stick-slip (``results["mechanisms"]
    ["hold_efforts"]``, :func:`rover_cosim.benchmark._hold_effort_facts`); None without those facts.

    * ``rows``: per controller label on the modelled path, ``predicted`` and ``measured`` (m^2/s^3), ``off``
      (|measured / predicted - 1|), ``agree`` (within :data:`HOLD_EFFORT_AGREE`); ``agree``: all of them;
    * ``path_m2_s3``: the path's own (E1, the largest over the rows); ``least``, ``most``: the rows with the least
      and the most measured, and (``over_path``) their multiples of it;
    * ``mirrors``: the other paths where a track reverses (``rover5.paths``), whose runs the model leaves to the
      modelled path's, and ``mirror_off``: the largest |their run's effort / the modelled path's run's - 1|
      (``mirror_same``: within :data:`MIRRORED`).
    """
    facts = (results.get("mechanisms") or {}).get("hold_efforts")
    if not facts:
        return None
    rows = []
    for label in results["controllers"]:
        for path, f in sorted(facts.get(label, {}).items()):
            case = next(iter(cases_for(results, scenario, label, path)), None)
            if case is None or case["status"] != "complete":
                continue
            measured = case["metrics"]["effort_m2_s3"]
            off = abs(measured / f["effort_m2_s3"] - 1.0)
            rows.append({"controller": label, "path": path, "predicted": f["effort_m2_s3"], "measured": measured,
                         "off": off, "agree": off <= HOLD_EFFORT_AGREE, "path_m2_s3": f["path_m2_s3"],
                         "over_path": measured / f["path_m2_s3"]})
    if not rows:
        return None
    modelled = sorted({r["path"] for r in rows})
    reversing = [p for p, f in results.get("rover5", {}).get("paths", {}).items() if f.get("reversals")]
    mirrors = [p for p in results["paths"] if p in reversing and p not in modelled]
    mirror_off = []
    for r in rows:
        for q in mirrors:
            case = next(iter(cases_for(results, scenario, r["controller"], q)), None)
            if case is not None and case["status"] == "complete":
                mirror_off.append(abs(case["metrics"]["effort_m2_s3"] / r["measured"] - 1.0))
    return {"rows": rows, "agree": all(r["agree"] for r in rows), "within": HOLD_EFFORT_AGREE,
            "disagree": [r for r in rows if not r["agree"]], "off": max(r["off"] for r in rows),
            "paths": modelled, "path_m2_s3": max(r["path_m2_s3"] for r in rows),
            "least": min(rows, key=lambda r: r["measured"]), "most": max(rows, key=lambda r: r["measured"]),
            "mirrors": mirrors, "mirror_off": max(mirror_off) if mirror_off else None,
            "mirror_same": bool(mirror_off) and max(mirror_off) <= MIRRORED}


#: The retuned-over-published ratio the holds as a disturbance predict (rover_cosim.mechanisms.motors) "agrees" with
#: the measured one within this relative difference: the model holds each track for R2's time at the path's own
#: rate, where the loop frees it sooner (tests/test_mechanisms_dynamic.py checks it against runs at another alpha).
MOTOR_SPEEDUP_AGREE = 0.2


def _worst_of(by_path, key):
    values = [f[key] for f in by_path.values()]
    return max(values) if values else None


def _motor_speedup(results, measured):
    """Why the retuned gains cut the error on the motors, or not: per controller, the ratio
    :func:`rover_cosim.mechanisms.motors.motor_speedup` predicts (the worst path's, as measured: each gains' largest
    settled RMS over the paths) beside the measured one (``measured``: the ``retuned_ratios``), alpha and the
    exponents k = -ln(ratio)/ln(alpha); the integral controller apart (its k_p, its omega_n published and
    retuned).  None without the facts."""
    facts = (results.get("mechanisms") or {}).get("motor_speedup")
    if not facts:
        return None
    seen = {r["controller"]: r["ratio"] for r in measured}
    laws, integral = [], None
    for base, by_path in facts.items():
        if base not in seen:
            continue
        predicted = _worst_of(by_path, "retuned_m") / _worst_of(by_path, "published_m")
        any_path = next(iter(by_path.values()))
        row = {"controller": base, "predicted": predicted, "measured": seen[base],
               "off": abs(seen[base] / predicted - 1.0), "paths": sorted(by_path)}
        if any_path["alpha"] is None:
            integral = {**row, "k_p": any_path["k_p"], "omega_n_published": any_path["omega_n_published"],
                        "omega_n_retuned": any_path["omega_n_retuned"], "agree": row["off"] <= MOTOR_SPEEDUP_AGREE}
            continue
        alpha = any_path["alpha"]
        row.update(alpha=alpha, k_predicted=-math.log(predicted) / math.log(alpha),
                   k_measured=-math.log(seen[base]) / math.log(alpha))
        row["agree"] = row["off"] <= MOTOR_SPEEDUP_AGREE
        laws.append(row)
    if not laws and integral is None:
        return None
    laws.sort(key=lambda r: results["controllers"].index(r["controller"]))
    reversals = max((len(f["reversals"]) for f in results.get("rover5", {}).get("paths", {}).values()), default=0)
    for r in laws:
        # a retuned variant held more often than the paths reverse a track: the model holds each track once there
        holds = _holds_of(results, r["controller"] + RETUNED)
        r["held_more"] = {"holds": holds, "reversals": reversals} if holds and holds > reversals else None
    texts = {key: iter(times_all([r[key] for r in laws] + ([integral[key]] if integral else [])))
             for key in ("predicted", "measured")}
    for r in laws + ([integral] if integral else []):
        r.update(predicted_text=next(texts["predicted"]), measured_text=next(texts["measured"]))
    return {"laws": laws, "integral": integral, "within": MOTOR_SPEEDUP_AGREE,
            "agreeing": [r for r in laws if r["agree"]], "disagreeing": [r for r in laws if not r["agree"]],
            "disagreeing_several": sum(not r["agree"] for r in laws) > 1}


#: The loop's longest hold (rover_cosim.mechanisms.retune_holds) "is" the run's within this, s: the runs' controller
#: holds its command for h = 1 ms where the model's is continuous, and both are counted in steps of h.
RETUNE_HOLD_TOL_S = 0.002
#: tests/test_mechanisms_retune.py checks the loop against runs over this first part of this path (two reversals).
RETUNE_TEST_WINDOW_S = 10.0
#: A hold that starts within this of a track's reversal (rover_cosim.rover5.track_reversals) is that reversal's
#: first, s.
RELEASE_NEAR_S = 0.05
RETUNE_TEST_PATH = "II"


def _retune_holds(results, scenario, measured):
    """What the loop with the tracks' stick-slip (eqs. H1, H2 of :mod:`rover_cosim.mechanisms.retune_holds`)
    predicts on the motors against the runs; None without its facts.

    * ``laws``: per retuned controller whose measured worst path the facts cover, the retuned-over-published ratio
      of the worst path's settled RMS error predicted (over the modelled paths) beside the measured (``measured``:
      the ``retuned_ratios``), ``off`` and ``agree`` (within :data:`AGREE`);
    * ``holds``: per controller label and modelled path, the holds a lap and the longest hold, predicted and
      measured; ``holds_agree``: every count equal and every longest hold within :data:`RETUNE_HOLD_TOL_S`;
      ``shortest``, ``longest``: the rows with the shortest and the longest longest hold; ``stick_s``: R2's;
      ``errors_off``: the largest |measured / predicted - 1| of the settled RMS errors themselves, over the rows;
    * ``again``: the controllers the loop holds more often than the path reverses a track, with the first hold of
      a reversal, the hold again after it and the time between the release and it (the model's, path ``path``).
    """
    facts = (results.get("mechanisms") or {}).get("retune_holds")
    if not facts:
        return None
    rover = results.get("rover5", {}).get("paths", {})
    seen = {r["controller"]: r["ratio"] for r in measured}
    laws = []
    for label, info in results.get("retuned", {}).items():
        base = info["controller"]
        if base not in seen or label not in facts or base not in facts:
            continue
        worst = _worst_path(results, scenario, label), _worst_path(results, scenario, base)
        if any(w not in facts[label] or w not in facts[base] for w in worst):
            continue
        predicted = max(f["settled_rms_error_m"] for f in facts[label].values()) / max(
            f["settled_rms_error_m"] for f in facts[base].values())
        laws.append({"controller": base, "predicted": predicted, "measured": seen[base],
                     "off": abs(seen[base] / predicted - 1.0)})
    laws.sort(key=lambda r: results["controllers"].index(r["controller"]))
    texts = {key: iter(times_all([r[key] for r in laws])) for key in ("predicted", "measured")}
    for r in laws:
        r.update(predicted_text=next(texts["predicted"]), measured_text=next(texts["measured"]),
                 agree=r["off"] <= AGREE)
    holds, again, errors_off = [], [], []
    for label in results["controllers"]:
        for path, f in sorted(facts.get(label, {}).items()):
            run = _motor(results, scenario, label, path, "holds"), _motor(results, scenario, label, path,
                                                                          "longest_hold_s")
            if run[0] is None:
                continue
            settled = _settled(results, scenario, label, path)
            if settled is not None and f["settled_rms_error_m"]:
                errors_off.append(abs(settled / f["settled_rms_error_m"] - 1.0))
            holds.append({"controller": label, "path": path, "holds": f["holds"], "longest_s": f["longest_hold_s"],
                          "measured_holds": run[0], "measured_longest_s": run[1],
                          "agree": f["holds"] == run[0] and abs(f["longest_hold_s"] - run[1]) <= RETUNE_HOLD_TOL_S})
            reversals = len(rover.get(path, {}).get("reversals", []))
            if label not in {a["controller"] for a in again} and f["holds"] > reversals:
                listed_ = [h for h in f["hold_list"] if h[2] > 0.0]
                first, second = listed_[0], next(h for h in listed_[1:] if h[1] == listed_[0][1])
                again.append({"controller": label, "path": path, "holds": f["holds"], "measured": run[0],
                              "twice": f["holds"] == 2 * reversals,
                              "reversals": reversals, "first_s": first[2], "again_s": second[2],
                              "after_s": second[0] - (first[0] + first[2])})
    if not holds:
        return None
    # the first hold of each reversal: the track's command when it is released against the path's own demand then
    releases = []
    for label in results["controllers"]:
        for path, f in sorted(facts.get(label, {}).items()):
            starts = [r["t_s"] for r in rover.get(path, {}).get("reversals", [])]
            for h in f["hold_list"]:
                t0, _, d, command, demand = (tuple(h) + (None, None))[:5]
                if d > 0.0 and command is not None and demand and any(abs(t0 - t) < RELEASE_NEAR_S for t in starts):
                    releases.append({"controller": label, "path": path, "ratio": abs(command / demand)})
    stick = [r["stick_s"] for f in rover.values() for r in f.get("reversals", [])]
    return {"laws": laws, "within": AGREE, "all_agree": bool(laws) and all(r["agree"] for r in laws),
            "disagreeing": [r for r in laws if not r["agree"]], "holds": holds,
            "holds_agree": all(h["agree"] for h in holds), "hold_tol_s": RETUNE_HOLD_TOL_S,
            "paths": sorted({h["path"] for h in holds}), "controllers": len({h["controller"] for h in holds}),
            "shortest": min(holds, key=lambda h: h["measured_longest_s"]),
            "longest": max(holds, key=lambda h: h["measured_longest_s"]),
            "stick_s": max(stick) if stick else None, "again": again,
            "release_least": min(releases, key=lambda r: r["ratio"]) if releases else None,
            "release_most": max(releases, key=lambda r: r["ratio"]) if releases else None,
            "test_window_s": RETUNE_TEST_WINDOW_S, "test_path": RETUNE_TEST_PATH,
            "errors_off": max(errors_off) if errors_off else None}


#: A peak current (or a longest hold, in seconds) the loop predicts "agrees" with the run's within this relative
#: difference (within HOLD_AGREE_S).
LOOP_CURRENT_AGREE = 0.01
HOLD_AGREE_S = 0.005
#: A track held again within this many seconds of its release is "held again at once" (a re-hold, s).
REHOLD_S = 0.5


def _peak_currents(results, scenario, done):
    """The peak motor currents (:mod:`rover_cosim.mechanisms.currents`): on the paths where no track is held, every
    run's peak against the running current (C1); where tracks are held, each controller's peak and longest hold
    against the loop's (``loop_peak``: the law, the tracks and the holds solved together through the lap's first
    two reversals; the lap's second half mirrors them, so it holds twice as often a lap), the worst path's; ``agree``
    within :data:`LOOP_CURRENT_AGREE` and :data:`HOLD_AGREE_S`.  None without the facts."""
    f = (results.get("mechanisms") or {}).get("currents")
    if not f:
        return None
    quiet, held = [], {}
    for c in done:
        m = c.get("motors")
        if m is None:
            continue
        if not m["holds"]:
            quiet.append(m["max_current_A"])
            continue
        loop = f.get("loop", {}).get(c["controller"], {}).get(c["path"])
        if loop is None:
            continue
        row = {"controller": c["controller"], "path": c["path"], "predicted_A": loop["peak_A"],
               "measured_A": m["max_current_A"], "predicted_hold_s": max(loop["holds_s"], default=0.0),
               "measured_hold_s": m["longest_hold_s"], "predicted_holds": 2 * len(loop["holds_s"]),
               "measured_holds": m["holds"]}
        row["off"] = row["measured_A"] / row["predicted_A"] - 1.0
        # a track freed that comes to rest again soon after (REHOLD_S): when, and for how long
        pairs = list(zip(loop.get("holds", []), loop.get("holds", [])[1:]))
        row["rehold"] = next(({"after_s": b["start_s"] - a["start_s"] - a["length_s"], "length_s": b["length_s"]}
                              for a, b in pairs if a["side"] == b["side"]
                              and b["start_s"] - a["start_s"] - a["length_s"] < REHOLD_S), None)
        row["hold_off_s"] = abs(row["measured_hold_s"] - row["predicted_hold_s"])
        if c["controller"] not in held or row["measured_A"] > held[c["controller"]]["measured_A"]:
            held[c["controller"]] = row
    out = {"running_A": f["running_A"], "breakaway_A": f["breakaway_A"], "c_v": f["c_v"]}
    if quiet:
        dev = _agreement([(f["running_A"], q) for q in quiet])
        out["quiet"] = {"paths": sorted({c["path"] for c in done if "motors" in c and not c["motors"]["holds"]}),
                        "deviation": dev, "highest_A": max(quiet), "agree": dev is not None and dev <= AGREE}
    if held:
        rows = sorted(held.values(), key=lambda r: r["measured_A"])
        rates = [x["at_path_rate_A"] for x in f["paths"].values() if x["at_path_rate_A"] is not None]
        counts = sorted({r["measured_holds"] for r in rows})
        out["held"] = {
            "paths": sorted({c["path"] for c in done if "motors" in c and c["motors"]["holds"]}), "rows": rows,
            "deviation": max(abs(r["off"]) for r in rows), "hold_off_s": max(r["hold_off_s"] for r in rows),
            "agree": all(abs(r["off"]) <= LOOP_CURRENT_AGREE and r["hold_off_s"] <= HOLD_AGREE_S for r in rows),
            "within": LOOP_CURRENT_AGREE, "within_s": HOLD_AGREE_S,
            "counts_agree": all(r["predicted_holds"] == r["measured_holds"] for r in rows),
            "usual_holds": min(counts), "more_held": [r for r in rows if r["measured_holds"] != min(counts)],
            "at_path_rate_A": max(rates) if rates else None,
            "below_every_run": bool(rates) and max(rates) < min(r["measured_A"] for r in rows)}
    return out


def _holds_of(results, label):
    """The most holds a lap ``label`` has in the scenario dynamic, over the paths."""
    return max((c["motors"]["holds"] for c in cases_for(results, "dynamic", label) if "motors" in c), default=None)


def hold_bound(results):
    """What the errors where a track is held may reach: the displacement (R2) and the tracks' lag behind their
    commands, the largest error any published law's continuous error equations with T_m in them leave without the
    friction (eq. M2 of :mod:`rover_cosim.mechanisms.motors`, ``lag_only_max_m``, over the paths where a track
    reverses); None on paths that never reverse a track.

    Returns
    -------
    dict or None
        {"displacement_m", "lag_m" (None without the mechanism's facts: then the bound is the displacement
        alone), "bound_m": their sum, "bound": bound_m / displacement_m}.
    """
    paths = results.get("rover5", {}).get("paths", {})
    shifts = [r["displacement_m"] for f in paths.values() for r in f.get("reversals", [])]
    if not shifts:
        return None
    shift = max(shifts)
    lags = [f["lag_only_max_m"] for by_path in ((results.get("mechanisms") or {}).get("motor_speedup") or {}).values()
            for f in by_path.values() if f.get("lag_only_max_m") is not None]
    lag = max(lags) if lags else None
    return {"displacement_m": shift, "lag_m": lag, "bound_m": shift + (lag or 0.0),
            "bound": (shift + (lag or 0.0)) / shift}


def _motor_facts(results, scenario, done, facts):
    """On the motors: the paths where no track is ever held; where the tracks reverse, the holds (R2) against the
    errors; the peak motor voltage against the battery and against a track's steady voltage at the top speed."""
    out = {}
    paths = results["paths"]
    quiet = [p for p in paths if p in facts.get("paths", {}) and not facts["paths"][p]["reversals"]]
    busy = {p: facts["paths"][p]["reversals"] for p in paths if facts.get("paths", {}).get(p, {}).get("reversals")}
    if quiet and not any(_motor(results, scenario, c["controller"], p, "holds") for c in done for p in quiet
                         if c["path"] == p):
        out["unheld_paths"] = quiet
    if busy:
        longest = max((c["motors"]["longest_hold_s"] for c in done if "motors" in c and c["path"] in busy),
                      default=None)
        stick = max(r["stick_s"] for rs in busy.values() for r in rs)
        shift = max(r["displacement_m"] for rs in busy.values() for r in rs)
        there = [c for c in done if c["path"] in busy]
        bound = hold_bound(results)
        high = max(there, key=lambda c: c["metrics"]["max_error_m"])
        out["holds"] = {
            "paths": list(busy), "reversals": sorted({len(r) for r in busy.values()}),
            "holds": sorted({_motor(results, scenario, c["controller"], c["path"], "holds") for c in there}),
            "longest_s": longest, "stick_s": stick, "sooner_in_the_loop": longest is not None and longest < stick,
            "deficit_m": max(r["deficit_m"] for rs in busy.values() for r in rs), "displacement_m": shift,
            "least": min(there, key=lambda c: c["metrics"]["max_error_m"]), "most": high,
            "most_over_displacement": high["metrics"]["max_error_m"] / shift,
            "within_displacement": high["metrics"]["max_error_m"] <= bound["bound_m"], "bound": bound["bound"],
            "lag_m": bound["lag_m"]}
    peak = max(done, key=lambda c: c["motors"]["max_voltage_V"] if "motors" in c else 0.0)
    V = facts.get("motors", {}).get("V_bat_V")
    limited = max((c["motors"]["voltage_limited_fraction"] or 0.0) for c in done if "motors" in c)
    if "motors" in peak and V:
        steady = facts.get("paths", {}).get(peak["path"], {})
        # the peak is a track's steady voltage at the path's top speed when the two agree to STEADY_V
        at = _tied([c for c in done if "motors" in c], lambda c: c["motors"]["max_voltage_V"],
                   lambda v: format(v, ".2f"))
        tied_paths = {p for g in at["groups"] for p in g["paths"]} if not at["every_run"] else set(paths)
        # every path at the peak: each one's steady voltage within STEADY_V of it (the paths' top speeds alike)
        steady = steady if steady and all(abs(peak["motors"]["max_voltage_V"] - facts.get("paths", {}).get(
            p, {}).get("steady_voltage_at_peak_V", math.inf)) <= STEADY_V for p in tied_paths | {peak["path"]}) \
            else None
        out["voltage"] = {"battery_V": V, "limited_fraction": limited, "never_limited": limited == 0, "peak": peak,
                          "at": at, "steady": steady}
    return out


def _motor(results, scenario, controller, path, key):
    case = next(iter(cases_for(results, scenario, controller, path)), None)
    return None if case is None or "motors" not in case else case["motors"][key]


def _odometry_lag(results, scenario, facts, published):
    """On path I (constant speed): the odometry's sample-and-hold lag, and the published controllers' settled
    RMS errors there, least and most; None without path I or without the odometry's facts."""
    lag = {p: f for p, f in facts.get("paths", {}).items() if p in results["paths"]}
    odo = facts.get("odometry", {})
    if "I" not in lag or not odo:
        return None
    values = [v for v in (_settled(results, scenario, c, "I") for c in published) if v is not None]
    if not values:
        return None
    return {"path": lag["I"], "odometry": odo, "mean_age_s": (odo["T_s"] - odo["step_s"]) / 2,
            "least_m": min(values), "most_m": max(values)}


# -- 8b. what sets the RMS errors with odometry (rover_cosim.mechanisms.odometry_rms) ---------------------

#: The worst path's RMS error after T_s the lead and the counts at uniform fractions predict (eqs. Q1, Q4 of
#: rover_cosim.mechanisms.odometry_rms) "agrees" with a run's within this relative difference: the size of what the
#: tracks' mean count fractions, which the prediction leaves at 1/2, move it by (a difference of 0.05 between the
#: tracks' moves path I's by 13 %).
ODOMETRY_RMS_AGREE = 0.2
#: tests/test_mechanisms_odometry_rms.py: Q4 with a run's own mean count fractions gives its RMS within this.
ODOMETRY_RMS_FRACTIONS = 0.1
#: tests/test_mechanisms_odometry_rms.py: with counts FINE_COUNTS times finer, a published controller's RMS error on
#: path I is the lead (Q1-Q2) within this, with and without the motors, and the integral controller's retuned gains'
#: the published gains' within it.
ODOMETRY_RMS_EXACT = 0.04
#: tests/test_mechanisms_odometry_rms.py: the controllers whose RMS error after 20 s on path I, with counts FINE_COUNTS
#: times finer, stays off the lead by more than ODOMETRY_RMS_AGREE, by scenario (their commands clipped, and on the
#: motors the battery's limit besides); the test checks PID (retuned) in both: in odometry it has the lead within
#: ODOMETRY_RMS_EXACT with fine counts.
ODOMETRY_RMS_FINE_OFF = {"odometry": (), "dynamic-odometry": ("PIDController" + RETUNED,)}
#: The scenarios of rover_cosim.mechanisms.odometry_rms (rover_cosim.benchmark.ODOMETRY_RMS).
ODOMETRY_RMS_SCENARIOS = ("odometry", "dynamic-odometry")
#: The runs on path I in which tests/test_mechanisms_odometry_rms.py checks Q4 with the run's own mean fractions (within
#: ODOMETRY_RMS_FRACTIONS), by scenario: on the motors the integral controller's is not within it (16 % below it), nor
#: are the retuned Kanayama's and PID's, whose commands are clipped (ODOMETRY_RMS_FRACTIONS_LIMITED checks them with the
#: lead at the limits), nor PID (retuned)'s without the motors.
ODOMETRY_RMS_FRACTIONS_CHECKED = {
    "odometry": ("IntegralController", "KanayamaController", "PIDController", "SlidingModeController",
                 "IntegralController" + RETUNED, "KanayamaController" + RETUNED, "SlidingModeController" + RETUNED),
    "dynamic-odometry": ("KanayamaController", "PIDController", "SlidingModeController",
                         "IntegralController" + RETUNED, "SlidingModeController" + RETUNED),
}
#: The runs on path I in which tests/test_mechanisms_odometry_rms.py checks Q4 with the run's own mean fractions and
#: the lead at the commands' limits (eqs. Q5-Q7 of rover_cosim.mechanisms.odometry_rms) within ODOMETRY_RMS_FRACTIONS,
#: by scenario: on the motors the retuned Kanayama's and PID's (plain Q4 is 11 % and 46 % above them); without, PID
#: (retuned)'s is not within it (22 % above: the model leaves out the odometry's arcs, which err while the tracks jump
#: with its clipped commands).
ODOMETRY_RMS_FRACTIONS_LIMITED = {
    "odometry": (),
    "dynamic-odometry": ("KanayamaController" + RETUNED, "PIDController" + RETUNED),
}


def _odometry_rms(results, scenario, f):
    """What the odometry scenarios' RMS paragraph states from :mod:`rover_cosim.mechanisms.odometry_rms` (via
    ``results["mechanisms"]["odometry_rms"]``, computed by :func:`rover_cosim.benchmark._odometry_rms_facts`): the
    prediction per path and on the worst path (the same for every controller), each controller's worst path
    measured against it (agreeing within :data:`ODOMETRY_RMS_AGREE` or not, with its largest share of commands at
    the limit), and the ratios the paragraph's other sentences state (``f``'s ``retuned_ratios`` and
    ``against_ratios``), which the model predicts to be 1.  None without the facts."""
    m = (results.get("mechanisms") or {}).get("odometry_rms")
    if not m or not m.get("paths"):
        return None
    paths = [p for p in results["paths"] if p in m["paths"]]
    if not paths:
        return None
    worst_path = max(paths, key=lambda p: m["paths"][p]["uniform_rms_m"])
    predicted = m["paths"][worst_path]["uniform_rms_m"]
    rows = []
    for c in results["controllers"]:
        measured = _worst_settled(results, scenario, c)
        if measured is None:
            continue
        cases = [x for x in cases_for(results, scenario, c) if x["status"] == "complete"]
        saturated = max((x["metrics"]["saturated_fraction"] or 0.0) for x in cases)
        off = measured / predicted - 1.0
        rows.append({"controller": c, "measured_m": measured, "off": off, "agree": abs(off) <= ODOMETRY_RMS_AGREE,
                     "saturated": saturated, "busy": saturated >= HELD_POSE_BUSY,
                     "fine_off": c in ODOMETRY_RMS_FINE_OFF.get(scenario, ()),
                     "limited": _limited_lead_row(results, scenario, c, m, paths)})
    if not rows:
        return None
    ripple = max((r["ripple_m"] for r in m.get("ripple", {}).values()), default=None)
    # the ratios Q1-Q4 predict to be 1: retuned over published, and with the motors over without (not over nominal)
    against = f.get("against_ratios") or [] if f.get("against") in ODOMETRY_RMS_SCENARIOS else []
    ratios = [r["ratio"] for r in (f.get("retuned_ratios") or []) + against]
    checked = [c for c in ODOMETRY_RMS_FRACTIONS_CHECKED.get(scenario, ()) if c in results["controllers"]]
    limited = [c for c in ODOMETRY_RMS_FRACTIONS_LIMITED.get(scenario, ()) if c in results["controllers"]]
    first = "I" if "I" in m["paths"] else worst_path
    groups = []
    for p in paths:
        value = m["paths"][p]["uniform_rms_m"]
        same = next((g for g in groups if format(g["m"], ".2e") == format(value, ".2e")), None)
        if same:
            same["paths"].append(p)
        else:
            groups.append({"paths": [p], "m": value})
    return {"paths": {p: m["paths"][p] for p in paths}, "groups": groups, "worst_path": worst_path, "predicted_m": predicted,
            "first": m["paths"][first], "first_path": first,
            "count_m": m["count_m"], "count_noise_m": m["count_noise_m"], "T_s": m["T_s"],
            "ripple_m": ripple, "ripple_share": math.hypot(m["paths"][first]["lead_m"], ripple or 0.0)
            / m["paths"][first]["lead_m"] - 1.0,
            "rows": rows, "agreeing": [r for r in rows if r["agree"]],
            "disagreeing": [r for r in rows if not r["agree"]],
            "least": min(rows, key=lambda r: r["measured_m"]), "most": max(rows, key=lambda r: r["measured_m"]),
            "within": ODOMETRY_RMS_AGREE, "fractions_within": ODOMETRY_RMS_FRACTIONS, "fractions_checked": checked,
            "fractions_limited": limited,
            "fractions_unchecked": [r["controller"] for r in rows if r["controller"] not in checked + limited],
            "exact_within": ODOMETRY_RMS_EXACT, "fine_counts": FINE_COUNTS,
            "ratios_least": min(ratios) if ratios else None, "ratios_most": max(ratios) if ratios else None,
            "motors": bool(scenario_entry(results, scenario).get("plant"))}


def _limited_lead_row(results, scenario, controller, m, paths):
    """A PID's run in an odometry ``scenario`` against eqs. (Q5)-(Q6) of :mod:`rover_cosim.mechanisms.odometry_rms`
    (``m``'s ``limited`` facts, :func:`rover_cosim.benchmark._limited_lead_facts`): the worst path predicted and
    measured, agreeing within :data:`ODOMETRY_RMS_AGREE` or not, and on path I (or the first of ``paths``) the
    predicted share of steps beyond the limit, the measured share at the limit, the predicted and measured RMS.
    None for a controller without them (only the PID's lead has Q6's share)."""
    lim = (m.get("limited") or {}).get(scenario, {}).get(controller)
    if not lim or not lim.get("shares"):
        return None
    cases = {x["path"]: x for x in cases_for(results, scenario, controller) if x["status"] == "complete"}
    known = [p for p in paths if p in lim["paths"] and p in cases]
    if not known:
        return None
    worst = max(known, key=lambda p: lim["paths"][p])
    measured = max(cases[p]["metrics"]["settled_rms_error_m"] for p in known)
    first = "I" if "I" in known else known[0]
    at_first = cases[first]["metrics"]["settled_rms_error_m"]
    off, first_off = measured / lim["paths"][worst] - 1.0, at_first / lim["paths"][first] - 1.0
    return {"predicted_m": lim["paths"][worst], "worst_path": worst, "measured_m": measured, "off": off,
            "agree": abs(off) <= ODOMETRY_RMS_AGREE, "first_path": first, "share": lim["shares"][first],
            "measured_share": cases[first]["metrics"]["saturated_fraction"] or 0.0,
            "first_predicted_m": lim["paths"][first], "first_measured_m": at_first, "first_off": first_off,
            "first_agree": abs(first_off) <= ODOMETRY_RMS_AGREE}


# -- 9. a pose held while the reference moves on (the odometry: rover_cosim.mechanisms) -----------------

#: A controller's wheel commands are at the limit "so often" (rover_cosim.mechanisms.held_pose) on this share of the steps or more,
#: on some path.
HELD_POSE_BUSY = 0.01
#: Predicted and measured shares of steps at the limit "agree" (rover_cosim.mechanisms.held_pose) within this, absolute.
HELD_POSE_AGREE = 0.02
#: tests/test_mechanisms.py's runs without the counts' dither have counts this many times finer than the Rover 5's.
FINE_COUNTS = 100
#: tests/test_mechanisms.py's runs on the motors with the battery out of the PI driver's reach: at this many
#: times its voltage.
BATTERY_OUT_OF_REACH = 2
#: ... where (and without the driver's anti-windup) the share at the limit on path I is the kinematic plant's
#: held-pose prediction within this, absolute (the test's tolerance).
MOTORS_HELD_POSE_WITHIN = 0.015


def held_pose_facts(results, scenario):
    """What :mod:`rover_cosim.mechanisms.held_pose` (a pose held while the reference moves on) predicts for
    the runs of an odometry ``scenario``, from ``results`` alone (no run): per controller whose law it models,
    the share of steps with a wheel command at the limit on each of paths I-III, and on the circle (path I) the
    outer wheel's ramp S and the headroom H = v_max - its need.  The gains are the published ones
    (:data:`rover_cosim.rover5.PUBLISHED`, the FMUs' defaults) with a retuned variant's parameters over them;
    T_s, h and the count are the odometry's (``results["rover5"]["odometry"]``).  None if there is nothing to
    predict.
    """
    odo = results.get("rover5", {}).get("odometry")
    paths = [p for p in results["paths"] if p in PATHS and p in results["path_facts"]]
    if not odo or "I" not in paths:
        return None
    out = {"T_s": odo["T_s"], "step_s": odo["step_s"], "count_m": odo["count_m"], "controllers": {}}
    v_r, omega_r = make_trajectory("I", results["path_facts"]["I"]["time_scale"]).body_velocity(0.0)
    out.update(speed_m_s=v_r, omega_r_rad_s=omega_r, reference_step_m=v_r * odo["step_s"])
    for label in results["controllers"]:
        base = results.get("retuned", {}).get(label, {}).get("controller", label)
        law = MECHANISM_LAWS.get(base, (None,))[0]
        cases = {c["path"]: c for c in cases_for(results, scenario, label) if c["status"] == "complete"}
        if law in (None, "integral") or base not in PUBLISHED or "I" not in cases:
            continue
        gains = {**PUBLISHED[base], **results.get("retuned", {}).get(label, {}).get("parameters", {})}
        v_max = next(iter(cases.values()))["metrics"]["v_max_m_s"]
        ramps = mechanisms.held_pose_ramp(law, gains, v_r, omega_r, WHEEL_BASE)
        outer = 0 if omega_r < 0 else 1
        out["controllers"][label] = {
            "ramp_m_s2": ramps[outer], "headroom_m_s": v_max - (v_r + 0.5 * WHEEL_BASE * abs(omega_r)),
            "predicted": {p: mechanisms.held_pose_saturation(p, results["path_facts"][p]["time_scale"], law, gains,
                                                             WHEEL_BASE, v_max, odo["T_s"])
                          for p in paths if p in cases},
            "measured": {p: cases[p]["metrics"]["saturated_fraction"] or 0.0 for p in paths if p in cases}}
    return out if out["controllers"] else None


def _held_pose(results, scenario):
    """Why controllers' wheel commands are at the limit so often with the odometry: :func:`held_pose_facts` for
    the controllers at the limit on :data:`HELD_POSE_BUSY` of the steps or more (``busy``, most on path I first),
    and what the sentences choose by: ``motors`` (on RoverPlantDynamic: the kinematic plant's prediction is a
    lower bound there, the battery adds the rest), ``agree`` (within :data:`HELD_POSE_AGREE` on every path).
    None when no controller is that busy, or the prediction does not apply (on the motors: when a measured
    share is below it)."""
    f = held_pose_facts(results, scenario)
    if f is None:
        return None
    c = f["controllers"]
    busy = sorted((k for k in c if max(c[k]["measured"].values()) >= HELD_POSE_BUSY),
                  key=lambda k: -c[k]["measured"]["I"])
    if not busy:
        return None
    T = f["T_s"]
    out = {**f, "busy": [{"controller": k, **c[k], "slope_m_s2": abs(c[k]["ramp_m_s2"]),
                          "half_band_m_s": abs(c[k]["ramp_m_s2"]) * T / 2} for k in busy],
           "motors": bool(scenario_entry(results, scenario).get("plant")),
           "deviation": max(abs(c[k]["measured"][p] - c[k]["predicted"][p]) for k in busy for p in c[k]["predicted"])}
    out["agree"] = out["deviation"] <= HELD_POSE_AGREE
    if out["motors"]:
        low = all(c[k]["measured"][p] >= c[k]["predicted"][p] for k in busy for p in c[k]["predicted"])
        V = results.get("rover5", {}).get("motors", {}).get("V_bat_V")
        if not low or not V:
            return None
        return {**out, "battery_V": V, "battery_out_of_reach_V": BATTERY_OUT_OF_REACH * V,
                "within": MOTORS_HELD_POSE_WITHIN}
    H = c[busy[0]]["headroom_m_s"]
    quiet = [k for k in c if k not in busy]
    top = max(abs(c[k]["ramp_m_s2"]) * T / 2 for k in quiet) if quiet else None
    # the other paths, those whose shares print the same (II and III have the same speeds) said once
    groups = {}
    for p in results["paths"]:
        if p != "I" and all(p in c[k]["predicted"] for k in busy):
            printed = tuple(share(c[k][key][p]) for key in ("predicted", "measured") for k in busy)
            groups.setdefault(printed, []).append(p)
    integral = [k for k in results["controllers"] if results.get("retuned", {}).get(k, {}).get("controller", k)
                == "IntegralController" and cases_for(results, scenario, k)]
    return {**out, "headroom_m_s": H, "published_half_band_m_s": top, "published_within": top is not None and top <= H,
            "along_step_m": f["speed_m_s"] * T, "heading_step_mrad": 1e3 * abs(f["omega_r_rad_s"]) * T,
            "count_over_step": f["count_m"] / f["reference_step_m"], "steps_per_hold": round(T / f["step_s"]),
            "fine_counts": FINE_COUNTS, "other_paths": [{"path": ps[0], "paths": ps} for ps in groups.values()],
            "integral_never_at_limit": bool(integral) and all(
                not (x["metrics"]["saturated_fraction"] or 0.0) for k in integral
                for x in cases_for(results, scenario, k) if x["status"] == "complete")}


# -- 10. the odometry on the motors (dynamic-odometry: rover_cosim.mechanisms.odometry_motors) ---------------

#: Predicted and measured shares of steps with a motor voltage at the battery's limit "agree" within this, absolute
#: (eq. M2; the largest difference seen is 2.1 percentage points, the retuned sliding mode on path II).
ODOMETRY_VOLTAGE_AGREE = 0.025
#: tests/test_mechanisms_dynodo.py's runs with the odometry exact: counts this many times finer, sampled every step.
EXACT_COUNTS = 100
#: The share of steps a published law's voltage is at the battery's limit that counts as reaching it.
REACHES = 0.0
#: The controllers tests/test_mechanisms_dynodo.py runs with only the held pose, and with only the counts, on path II.
HOLDS_TESTED = ("PIDController (retuned)", "KanayamaController (retuned)")
#: The controllers whose holds in runs with only the held pose (counts EXACT_COUNTS times finer) on path II
#: tests/test_mechanisms_dynodo.py sets against reversal_holds' (the sawtooth alone), and the factor it allows.
HOLDS_MODELLED = ("PIDController (retuned)", "KanayamaController (retuned)", "PIDController", "KanayamaController")
HOLDS_MODEL_FACTOR = 2


def _odometry_motors(results, scenario, done):
    """What the dynamic-odometry paragraph states from :mod:`rover_cosim.mechanisms.odometry_motors` (via
    ``results["mechanisms"]["odometry_motors"]``, computed by :func:`rover_cosim.benchmark._odometry_motors_facts`),
    against the runs; None without those facts.

    * ``lag``: eq. (M1) where a track reverses: the robot's speed there, the sample's age and the count's shares
      of L, and L; ``over``: per controller whose largest error on paths II/III is beyond :func:`hold_bound` (the
      displacement, R2, and the tracks' lag), its largest error over the lap and after T_s, each against the dynamic scenario's plus L,
      and ``over_agree`` (all within the tolerance, r dphi/4); ``within_bound``: every run's largest error is at
      most :func:`hold_bound` plus L and the tolerance;
    * ``voltage``: eq. (M2): on path I the published laws' voltage bands against the headroom, and per modelled
      controller the predicted and measured shares at the battery's limit on every path, ``voltage_agree``;
    * ``holds``: eq. (M3): per modelled controller the predicted holds a lap (mean over the sawtooth's phases,
      least, most) against the measured, and which of them the measured count lies within.
    """
    m = (results.get("mechanisms") or {}).get("odometry_motors")
    if not m:
        return None
    paths = [p for p in results["paths"] if m["paths"].get(p, {}).get("reversals")]
    analysis = results.get("rover5", {}).get("paths", {})
    out = {"lag": None, "over": [], "over_agree": False, "within_bound": False, "voltage": None, "holds": None,
           "exact_counts": EXACT_COUNTS, "holds_tested": [k for k in HOLDS_TESTED if k in results["controllers"]],
           "holds_modelled": [k for k in HOLDS_MODELLED if k in results["controllers"]],
           "holds_model_factor": HOLDS_MODEL_FACTOR}
    if paths and all(analysis.get(p, {}).get("reversals") for p in paths):
        facts = m["paths"][paths[0]]
        rev = max((r for p in paths for r in m["paths"][p]["reversals"]), key=lambda r: r["lag_m"])
        T_s, h, count = facts["T_s"], facts["step_s"], facts["count_m"]
        bound = hold_bound(results)
        shift = bound["displacement_m"]
        lag, tol = rev["lag_m"], facts["tolerance_m"]
        out["lag"] = {"speed_m_s": rev["speed_m_s"], "age_m": rev["speed_m_s"] * (T_s - h) / 2.0,
                      "count_part_m": count / 2.0, "lag_m": lag, "tolerance_m": tol, "T_s": T_s, "step_s": h,
                      "count_m": count, "displacement_m": shift, "tracks_lag_m": bound["lag_m"],
                      "bound_m": bound["bound_m"] + lag + tol, "paths": paths}
        there = [c for c in done if c["path"] in paths]
        out["within_bound"] = bool(there) and all(c["metrics"]["max_error_m"] <= out["lag"]["bound_m"] for c in there)
        for label in results["controllers"]:
            runs = [c for c in there if c["controller"] == label]
            if not runs:
                continue
            worst = max(runs, key=lambda c: c["metrics"]["max_error_m"])
            if worst["metrics"]["max_error_m"] <= bound["bound_m"]:
                continue
            dyn = _metrics_of(results, "dynamic", label, worst["path"])
            if dyn is None:
                continue
            settled = max(runs, key=lambda c: c["metrics"]["settled_max_error_m"] or 0.0)
            row = {"controller": label, "path": worst["path"], "measured_m": worst["metrics"]["max_error_m"],
                   "dynamic_m": dyn["max_error_m"], "predicted_m": dyn["max_error_m"] + lag,
                   "settled_measured_m": settled["metrics"]["settled_max_error_m"],
                   "settled_predicted_m": (dyn["settled_max_error_m"] or 0.0) + lag}
            row["deviation_m"] = max(abs(row["measured_m"] - row["predicted_m"]),
                                     abs(row["settled_measured_m"] - row["settled_predicted_m"]))
            out["over"].append(row)
        out["over_agree"] = bool(out["over"]) and all(r["deviation_m"] <= tol for r in out["over"])
    controllers = m.get("controllers", {})
    modelled = [k for k in results["controllers"] if k in controllers]
    if modelled:
        measured = {k: {c["path"]: c["motors"]["voltage_limited_fraction"] or 0.0 for c in done
                        if c["controller"] == k and "motors" in c} for k in modelled}
        rows = [{"controller": k, "predicted": controllers[k]["voltage_limited"], "measured": measured[k],
                 "start": controllers[k]["start"].get("I")} for k in modelled]
        deviation = max(abs(r["measured"][p] - r["predicted"][p]) for r in rows for p in r["predicted"]
                        if p in r["measured"])
        published = [r for r in rows if r["controller"] not in results.get("retuned", {})]
        dynamic_peak = max((c["motors"]["max_voltage_V"] for c in cases_for(results, "dynamic")
                            if c["status"] == "complete" and "motors" in c), default=None)
        reach = [r for r in published if r["measured"].get("I", 0.0) > REACHES]
        integral = [{"controller": c["controller"], "share": c["motors"]["voltage_limited_fraction"]} for c in done
                    if c["path"] == "I" and "motors" in c and c["controller"] not in controllers and
                    c["controller"] not in results.get("retuned", {}) and
                    (c["motors"]["voltage_limited_fraction"] or 0.0) > REACHES]
        start = next((r["start"] for r in published if r["start"]), None)
        T_s = next(iter(m["paths"].values()))["T_s"] if m["paths"] else None
        out["voltage"] = {"rows": rows, "published": [r for r in published if r["start"]], "deviation": deviation,
                          "T_s": T_s,
                          "agree": deviation <= ODOMETRY_VOLTAGE_AGREE, "within": ODOMETRY_VOLTAGE_AGREE,
                          "dynamic_peak_V": dynamic_peak, "reach": reach, "unmodelled": integral, "start": start,
                          "battery_V": results.get("rover5", {}).get("motors", {}).get("V_bat_V"),
                          "retuned": [r for r in rows if r["controller"] in results.get("retuned", {})]}
        held = [k for k in modelled if any(p in controllers[k]["holds"] for p in paths)]
        hrows = []
        for k in held:
            p = next(p for p in paths if p in controllers[k]["holds"])
            pred = controllers[k]["holds"][p]
            got = _motor(results, scenario, k, p, "holds")
            hrows.append({"controller": k, "path": p, **pred, "measured": got,
                          "within": got is not None and pred["least"] <= got <= pred["most"]})
        if hrows:
            dynamic_holds = sorted({_motor(results, "dynamic", c, p, "holds") for c in results["controllers"]
                                    for p in paths} - {None})
            out["holds"] = {"rows": hrows, "agree": [r for r in hrows if r["within"]], "phases": hrows[0]["phases"],
                            "disagree": [r for r in hrows if not r["within"]], "dynamic_holds": dynamic_holds}
    out["holds_loop"] = _odometry_holds(results, scenario, paths)
    return out


#: The closed loop of a reversal (rover_cosim.mechanisms.odometry_holds) "predicts" a lap's holds when the measured
#: count is within this many of its standard deviations over the counts' fractions at the windows' starts.
HOLDS_LOOP_SDS = 2.0
#: tests/test_mechanisms_dynodo_holds.py: with only the held pose (counts EXACT_COUNTS times finer) the loop's holds at
#: path II's first reversal are the run's within this relative difference (PID (retuned), Kanayama (retuned)).
HOLDS_HELD_POSE_WITHIN = 0.2
#: The same loop run from the lap's start (rover_cosim.mechanisms.odometry_holds.start_holds) "gives" a lap's holds when
#: its count is the measured within this many holds.
HOLDS_START_WITHIN = 1


def _odometry_holds(results, scenario, paths):
    """The holds a lap each reversal's loop, closed, predicts (``results["mechanisms"]["odometry_holds"]``, computed by
    :func:`rover_cosim.benchmark._odometry_holds_facts`) against the runs' on the first path where a track reverses,
    per controller: ``rows`` (mean, sd, least, most, measured, ``within``: |measured - mean| <= HOLDS_LOOP_SDS sd),
    ``agree``, ``disagree``; None without those facts."""
    facts = (results.get("mechanisms") or {}).get("odometry_holds")
    if not facts or not paths:
        return None
    rows = []
    for label in results["controllers"]:
        path = next((p for p in paths if p in facts.get(label, {})), None)
        got = _motor(results, scenario, label, path, "holds") if path else None
        if got is None:
            continue
        f = facts[label][path]
        rows.append({"controller": label, "path": path, "mean": f["mean"], "sd": f["sd"], "least": f["least"],
                     "most": f["most"], "phases": f["phases"], "measured": got,
                     "within": abs(got - f["mean"]) <= HOLDS_LOOP_SDS * f["sd"]})
        start = f.get("from_start")
        if start:
            rows[-1].update(from_start=start["holds"], drift_removed=start["drift_removed"],
                            drift_lead_s=start["drift_removed_lead_s"], lagged=start.get("lagged"),
                            start_within=abs(got - start["holds"]) <= HOLDS_START_WITHIN)
    if not rows:
        return None
    disagree = [r for r in rows if not r["within"]]
    started = [r for r in rows if "from_start" in r]
    start = None
    if started:
        exact = [r for r in started if r["from_start"] == r["measured"]]
        start = {"rows": started, "exact": exact, "off": [r for r in started if r not in exact and r["start_within"]],
                 "disagree": [r for r in started if not r["start_within"]], "within": HOLDS_START_WITHIN,
                 "drift_lead_s": started[0]["drift_lead_s"],
                 "drift": [dict(r, factor=r["from_start"] / r["drift_removed"]) for r in disagree
                           if "from_start" in r and r["start_within"] and r["drift_removed"]]}
        start.update(_lagged_holds(started))
    return {"rows": rows, "agree": [r for r in rows if r["within"]], "disagree": disagree,
            "disagree_several": len(disagree) > 1, "sds": HOLDS_LOOP_SDS, "grid": rows[0]["phases"] ** 2, "paths": paths,
            "lead_s": facts[rows[0]["controller"]][rows[0]["path"]]["lead_s"], "held_pose_within": HOLDS_HELD_POSE_WITHIN,
            "held_pose_tested": [k for k in ("PIDController (retuned)", "KanayamaController (retuned)")
                                 if k in results["controllers"]],
            "start": start}


def _lagged_holds(started):
    """The integral controller's from-start loop with its command a step behind the run's (eq. H2 of
    rover_cosim.mechanisms.odometry_holds, ``lag=1``), beside the loop as the FMU steps it: ``lagged`` (the rows that
    have it) and ``lag_parts`` (whether, for each of them, the loop as the FMU steps it gives the measured count and
    the lagged one does not: the step is what parted the model from the runs)."""
    lagged = [r for r in started if r.get("lagged") is not None]
    return {"lagged": lagged, "lag_parts": bool(lagged) and all(
        r["from_start"] == r["measured"] != r["lagged"] for r in lagged)}


# -- 10b. the voltages and currents with the odometry (rover_cosim.mechanisms.odometry_voltage) -----------------

#: A predicted and a measured peak voltage "agree" within this, V; peak currents within VOLTAGE_CURRENT_AGREE, A;
#: shares of steps at the battery within VOLTAGE_SHARE_AGREE, absolute.
VOLTAGE_PEAK_AGREE = 0.05
VOLTAGE_CURRENT_AGREE = 0.05
VOLTAGE_SHARE_AGREE = ODOMETRY_VOLTAGE_AGREE
#: The integral controller's share of steps at the battery from its loop's answer to the counts' steps (eq. V6 of
#: rover_cosim.mechanisms.odometry_voltage) agrees with a run's within this (a fraction of the steps: 0.2 points).
COUNT_NOISE_SHARE_AGREE = 0.002
#: tests/test_mechanisms_dynodo_volts.py checks that a start's steps at the battery all lie within this of the start, s.
VOLTAGE_START_SPAN = 0.1
#: The integral controller's share at the battery on a path against its share on the first path, from the loop with
#: the counts (eq. V7 of rover_cosim.mechanisms.odometry_voltage), agrees with the runs' ratio within this (relative;
#: set after the first comparison: the runs' shares on paths II and III are a few dozen steps in a handful of bursts).
COUNT_LOOP_RATIO_AGREE = 0.25


def _odometry_voltage(results, done):
    """What the dynamic-odometry paragraph states from :mod:`rover_cosim.mechanisms.odometry_voltage` (via
    ``results["mechanisms"]["odometry_voltage"]``, :func:`rover_cosim.benchmark._odometry_voltage_facts`): per run,
    the predicted peak voltage (the steady model's, or the start's when that reaches the battery, clipped at it),
    share at the battery (path I, constant) and peak current against the measured; None without those facts."""
    m = (results.get("mechanisms") or {}).get("odometry_voltage")
    V = results.get("rover5", {}).get("motors", {}).get("V_bat_V")
    if not m or V is None:
        return None
    rows = []
    for c in done:
        pred = m.get(c["controller"], {}).get(c["path"])
        if pred is None or "motors" not in c:
            continue
        start = pred["start_top_V"] is not None and pred["start_top_V"] >= V
        peak = V if start else min(V, pred["peak_V"])
        got = c["motors"]
        # the larger of the steady model's peak current and the start's (eq. V4), where the start is modelled
        current = max(pred["peak_A"], pred.get("start_peak_A") or 0.0)
        rows.append({"controller": c["controller"], "path": c["path"], "predicted_V": peak, "steady_V": pred["peak_V"],
                     "no_counts_V": pred["no_counts_peak_V"], "start": start, "start_top_V": pred["start_top_V"],
                     "start_offset_V": pred["start_offset_V"], "measured_V": got["max_voltage_V"],
                     "predicted_share": pred["limited"], "measured_share": got["voltage_limited_fraction"] or 0.0,
                     "predicted_A": current, "steady_A": pred["peak_A"], "start_A": pred.get("start_peak_A"),
                     "measured_A": got["max_current_A"],
                     "peak_agrees": abs(peak - got["max_voltage_V"]) <= VOLTAGE_PEAK_AGREE,
                     "current_agrees": abs(current - got["max_current_A"]) <= VOLTAGE_CURRENT_AGREE})
    if not rows:
        return None
    first = [r for r in rows if r["path"] == results["paths"][0]]
    for r in first:
        # within the tolerance, and at the battery on some step or none as measured (the start counts)
        reaches = r["predicted_share"] > 0 or r["start"]
        r["share_agrees"] = abs(r["predicted_share"] - r["measured_share"]) <= VOLTAGE_SHARE_AGREE and \
            reaches == (r["measured_share"] > 0)
    starts = [r for r in first if r["start"] and r["steady_V"] < V * (1 - 1e-9)]
    reversing = {p for p, x in ((results.get("mechanisms") or {}).get("odometry_motors") or {}).get("paths", {}).items()
                 if x.get("reversals")}
    margins = [{"controller": c, "path": p, "phase_margin_deg": x["phase_margin_deg"]} for c, by in m.items()
               for p, x in by.items() if p == results["paths"][0] and x.get("phase_margin_deg") is not None]
    window = next(iter(next(iter(m.values())).values()))["window_s"]
    return {"count_noise": _count_noise(results, done, V), "count_loop": _count_loop(results, done, V),
            "battery_V": V, "path": results["paths"][0], "rows": rows, "within_V": VOLTAGE_PEAK_AGREE,
            "window_s": window, "start_span_s": VOLTAGE_START_SPAN,
            "within_A": VOLTAGE_CURRENT_AGREE, "within_share": VOLTAGE_SHARE_AGREE,
            "peaks_agree": [r for r in rows if r["peak_agrees"]], "peaks_disagree": [r for r in rows if not r["peak_agrees"]],
            "starts": starts, "shares_agree": [r for r in first if r["share_agrees"]],
            "shares_disagree": [r for r in first if not r["share_agrees"]],
            "currents_agree": [r for r in rows if r["current_agrees"]],
            "currents_disagree": [r for r in rows if not r["current_agrees"] and r["path"] not in reversing],
            "currents_reversing": [r for r in rows if not r["current_agrees"] and r["path"] in reversing],
            "reversing_paths": sorted(reversing), "margins": margins,
            "unexplained": [{"controller": c} for c in results["controllers"]
                            if c in {r["controller"] for r in rows if not r["peak_agrees"]} |
                            {r["controller"] for r in first if not r["share_agrees"]}]}


def _count_noise(results, done, V):
    """The integral controller's closed steering loop against the counts' steps (eqs. V5, V6 of
    :mod:`rover_cosim.mechanisms.odometry_voltage`, ``results["mechanisms"]["odometry_count_noise"]``): per run, the
    predicted share of steps at the battery and peak voltage against the measured; None without those facts."""
    m = (results.get("mechanisms") or {}).get("odometry_count_noise")
    if not m:
        return None
    rows = []
    for c in done:
        pred = m.get(c["controller"], {}).get(c["path"])
        if pred is None or "motors" not in c:
            continue
        got = c["motors"]
        share = got["voltage_limited_fraction"] or 0.0
        rows.append({"controller": c["controller"], "path": c["path"], "sigma_V": pred["sigma_u_V"],
                     "resonance_rad_s": pred["resonance_rad_s"], "predicted_share": pred["limited"],
                     "measured_share": share, "predicted_V": pred["peak_V"], "measured_V": got["max_voltage_V"],
                     "share_agrees": abs(pred["limited"] - share) <= COUNT_NOISE_SHARE_AGREE,
                     "peak_agrees": abs(pred["peak_V"] - got["max_voltage_V"]) <= VOLTAGE_PEAK_AGREE})
    if not rows:
        return None
    sigmas = [r for r in rows if r["path"] == results["paths"][0]]
    return {"rows": rows, "sigmas": sigmas, "within_share": COUNT_NOISE_SHARE_AGREE, "within_V": VOLTAGE_PEAK_AGREE,
            "agree": [r for r in rows if r["share_agrees"] and r["peak_agrees"]],
            "disagree": [r for r in rows if not (r["share_agrees"] and r["peak_agrees"])]}


def _count_loop(results, done, V):
    """The integral controller's steering loop with the counts as the odometry counts them (eqs. V7, V8 of
    :mod:`rover_cosim.mechanisms.odometry_voltage`, ``results["mechanisms"]["odometry_count_loop"]``): per run, the
    predicted share of steps at the battery, peak voltage and peak current against the measured, the same loop's with
    fresh fractions (V5's assumption) and V6's; each path's share against the first path's; None without the facts."""
    m = (results.get("mechanisms") or {}).get("odometry_count_loop")
    if not m:
        return None
    normal = (results.get("mechanisms") or {}).get("odometry_count_noise") or {}
    first_path = results["paths"][0]
    rows = []
    for c in done:
        pred = m.get(c["controller"], {}).get(c["path"])
        if pred is None or "motors" not in c:
            continue
        got, loop, fresh = c["motors"], pred["counts"], pred["fresh"]
        v6 = normal.get(c["controller"], {}).get(c["path"])
        rows.append({"controller": c["controller"], "path": c["path"], "predicted_share": loop["limited"],
                     "predicted_V": loop["peak_V"], "predicted_A": loop["peak_A"], "sigma_V": loop["sigma_V"],
                     "sigma_top_V": loop["sigma_top_V"], "fresh_sigma_top_V": fresh["sigma_top_V"],
                     "fresh_V": fresh["peak_V"], "top_m_s": loop["top_m_s"], "top_counts": loop["top_counts"],
                     "other_counts": loop["other_counts"], "top_band_m_s": loop["top_band_m_s"],
                     "normal_share": v6["limited"] if v6 else None,
                     "normal_V": v6["peak_V"] if v6 else None,
                     "measured_share": got["voltage_limited_fraction"] or 0.0, "measured_V": got["max_voltage_V"],
                     "measured_A": got["max_current_A"],
                     "peak_agrees": abs(loop["peak_V"] - got["max_voltage_V"]) <= VOLTAGE_PEAK_AGREE,
                     "current_agrees": abs(loop["peak_A"] - got["max_current_A"]) <= VOLTAGE_CURRENT_AGREE})
    if not rows:
        return None
    # each path's share against the first path's, for the controllers at the battery on the first path
    ratios = []
    for r in rows:
        base = next((x for x in rows if x["controller"] == r["controller"] and x["path"] == first_path), None)
        if r["path"] == first_path or base is None or not (base["measured_share"] and base["predicted_share"]):
            continue
        measured = r["measured_share"] / base["measured_share"]
        predicted = r["predicted_share"] / base["predicted_share"]
        normal_ratio = (r["normal_share"] / base["normal_share"]) if r["normal_share"] is not None and \
            base["normal_share"] else None
        ratios.append({**r, "measured_ratio": measured, "predicted_ratio": predicted, "normal_ratio": normal_ratio,
                       "ratio_agrees": measured > 0 and abs(predicted / measured - 1.0) <= COUNT_LOOP_RATIO_AGREE})
    at_battery = [r for r in rows if r["measured_share"] > 0]
    published = [r for r in rows if r["controller"] == next(x["controller"] for x in at_battery)] if at_battery else []
    reversing = {p for p, x in ((results.get("mechanisms") or {}).get("odometry_motors") or {}).get("paths", {}).items()
                 if x.get("reversals")}
    return {"rows": rows, "first_path": first_path, "published": published, "top_band_m_s": rows[0]["top_band_m_s"],
            "at_battery": at_battery, "ratios": ratios, "within_ratio": COUNT_LOOP_RATIO_AGREE,
            "within_V": VOLTAGE_PEAK_AGREE, "within_A": VOLTAGE_CURRENT_AGREE,
            "peaks": [r for r in rows if r["predicted_V"] < V * (1 - 1e-9) or r["measured_V"] < V * (1 - 1e-9)],
            "peaks_agree": [r for r in rows if r["peak_agrees"]],
            "currents_agree": [r for r in rows if r["current_agrees"]],
            "currents_disagree": [r for r in rows if not r["current_agrees"] and r["path"] not in reversing],
            "currents_released": [r for r in rows if not r["current_agrees"] and r["path"] in reversing]}


#: A peak current odometry_currents' closed loop predicts "agrees" with a run's within this, A (the open-loop
#: model's tolerance); and the loop without the counts' steps with the open-loop model's, within the same.
ODOMETRY_CURRENT_AGREE = VOLTAGE_CURRENT_AGREE


def _odometry_currents(results, done, voltage):
    """What the dynamic-odometry paragraph states from :mod:`rover_cosim.mechanisms.odometry_currents` (via
    ``results["mechanisms"]["odometry_currents"]``, :func:`rover_cosim.benchmark._odometry_currents_facts`): per
    run of the retuned PID and sliding mode, the closed loop's peak current against the measured, where it comes
    (the start or not, the nearest reversal, the voltage and the track's and path's speeds there), the start's peak
    with the start's lead removed, and the loop's peak without the counts' steps against the open-loop model's
    (``voltage``: :func:`_odometry_voltage`'s); and the open-loop model's misses it leaves.  None without the facts."""
    m = (results.get("mechanisms") or {}).get("odometry_currents")
    if not m or not voltage:
        return None
    start_s = m["start_s"]
    opened = {(r["controller"], r["path"]): r for r in voltage["rows"]}
    sampling = ((results.get("mechanisms") or {}).get("odometry_motors") or {}).get("paths", {})
    rows = []
    for c in done:
        pred = m["by"].get(c["controller"], {}).get(c["path"])
        if pred is None or "motors" not in c or (c["controller"], c["path"]) not in opened:
            continue
        loop, fine, got = pred["loop"], pred["fine"], c["motors"]["max_current_A"]
        at_start = loop["t_s"] <= start_s
        gaps = [abs(loop["t_s"] - t) for t in pred["reversals_s"]]
        open_A = opened[(c["controller"], c["path"])]["predicted_A"]
        rows.append({"controller": c["controller"], "path": c["path"], "predicted_A": loop["peak_A"],
                     "measured_A": got, "agrees": abs(loop["peak_A"] - got) <= ODOMETRY_CURRENT_AGREE,
                     "t_s": loop["t_s"], "side": loop["side"], "voltage_V": loop["voltage_V"],
                     "speed_m_s": loop["speed_m_s"], "need_m_s": loop["need_m_s"], "i1_A": loop["i1_A"],
                     "at_start": at_start, "start_A": loop["spans"][0], "rest_A": loop["spans"][1],
                     # the sawtooth's top step: the step that ends at a sample (a multiple of T_s)
                     "at_top": c["path"] in sampling and abs(loop["t_s"] / sampling[c["path"]]["T_s"] -
                                                            round(loop["t_s"] / sampling[c["path"]]["T_s"])) < 1e-6,
                     "lead_m": pred["lead_m"], "lead_start_A": pred["lead_start_A"],
                     "reversal_gap_s": min(gaps) if gaps else None, "fine_A": fine["peak_A"], "open_A": open_A,
                     "open_agreed": opened[(c["controller"], c["path"])]["current_agrees"],
                     "fine_agrees": abs(fine["peak_A"] - open_A) <= ODOMETRY_CURRENT_AGREE})
    if not rows:
        return None
    explained = {(r["controller"], r["path"]) for r in rows if r["agrees"]}
    missed = [r for r in rows if not r["open_agreed"]]
    return {"rows": rows, "within_A": ODOMETRY_CURRENT_AGREE, "start_s": start_s, "fine_counts": m["fine_counts"],
            "deviation_A": max(abs(r["predicted_A"] - r["measured_A"]) for r in rows),
            "agree": [r for r in rows if r["agrees"]], "disagree": [r for r in rows if not r["agrees"]],
            "missed": missed, "missed_fine_agree": all(r["fine_agrees"] for r in missed),
            "explained": [r for r in missed if r["agrees"]],
            "missed_at_top": bool(missed) and all(r["at_top"] for r in missed),
            "controllers": [k for k in results["controllers"] if any(r["controller"] == k for r in rows)],
            "paths": [p for p in results["paths"] if any(r["path"] == p for r in rows)],
            "left_disagree": [r for r in voltage["currents_disagree"] if (r["controller"], r["path"]) not in explained],
            "left_reversing": [r for r in voltage["currents_reversing"]
                               if (r["controller"], r["path"]) not in explained]}


def _slip(facts, paths, done, chi):
    """With slip: what a robot that kept its odometry's pose on the path would be off by, per path, against the
    runs' settled max errors (least and most, per path)."""
    pred = {p: facts["paths"][p]["slip"]["settled_max_error_m"] for p in paths if p in facts.get("paths", {})}
    if not pred:
        return None
    seen = {p: [c["metrics"]["settled_max_error_m"] for c in done if c["path"] == p] for p in pred}
    # least and most print the same (the template's length: .2e)
    seen = [{"path": p, "least_m": min(v), "most_m": max(v), "same": format(min(v), ".2e") == format(max(v), ".2e")}
            for p, v in seen.items() if v]
    return {"chi": chi, "predicted": [{"path": p, "off_m": v} for p, v in pred.items()], "seen": seen,
            "seen_same": bool(seen) and all(x["same"] for x in seen)}


#: With slip, a run's peak voltage and peak current "are" the scenario it adds to's within VOLTAGE_PEAK_AGREE V and
#: VOLTAGE_CURRENT_AGREE A; a hold count predicted by the loop from the lap's start with chi is the run's exactly, its
#: longest hold within RETUNE_HOLD_TOL_S.


def _slip_why(results, scenario, done, against):
    """Why the slip scenario's voltage table and efforts are what they are (:mod:`rover_cosim.mechanisms.slip`, eq.
    SL1: chi reaches the loop only through the yaw inertia each track carries; ``results["mechanisms"]["slip"]``,
    :func:`rover_cosim.benchmark._slip_facts`), against the runs and against ``against`` (dynamic-odometry):

    * ``plant``: the yaw inertia per track with slip and without, and the tracks' turning time constants;
    * ``holds``: per controller, the loop from the lap's start with chi (holds a lap, longest hold) against the run's,
      ``exact`` and ``off``;
    * ``counts``: the integral controller's answer to the counts' steps with chi (V5, V6) per path, the share at the
      battery and the peak against the run's and ``against``'s share;
    * ``held``: the held pose's share (M2, no track inertia in it) on the first path against the runs';
    * ``same``: per run, the peak voltage and current against ``against``'s, ``differ``: those not within the
      tolerances;
    * ``efforts``: the efforts summed over the paths here and in ``against``, the largest relative difference.

    None without the facts."""
    m = (results.get("mechanisms") or {}).get("slip")
    if not m or not m.get("plant"):
        return None
    rover = results.get("rover5", {}).get("paths", {})
    reversing = [p for p in results["paths"] if rover.get(p, {}).get("reversals")]
    holds = []
    for label in results["controllers"]:
        by_path = m["controllers"].get(label, {}).get("holds", {})
        path = next((p for p in reversing if p in by_path), None)
        got = _motor(results, scenario, label, path, "holds") if path else None
        if got is None:
            continue
        pred, longest = by_path[path], _motor(results, scenario, label, path, "longest_hold_s")
        holds.append({"controller": label, "path": path, "predicted": pred["holds"], "measured": got,
                      "predicted_s": pred["longest_s"], "measured_s": longest,
                      "against": _motor(results, against, label, path, "holds"),
                      "agree": pred["holds"] == got and abs(pred["longest_s"] - longest) <= RETUNE_HOLD_TOL_S})
    counts, held, same = [], [], []
    first = results["paths"][0]
    for c in done:
        if "motors" not in c:
            continue
        entry, got = m["controllers"].get(c["controller"], {}), c["motors"]
        share = got["voltage_limited_fraction"] or 0.0
        pred = entry.get("count_noise", {}).get(c["path"])
        if pred is not None:
            counts.append({"controller": c["controller"], "path": c["path"], **pred, "measured_share": share,
                           "measured_V": got["max_voltage_V"],
                           "against_share": _motor(results, against, c["controller"], c["path"],
                                                   "voltage_limited_fraction") or 0.0,
                           "agree": abs(pred["limited"] - share) <= COUNT_NOISE_SHARE_AGREE
                           and abs(pred["peak_V"] - got["max_voltage_V"]) <= VOLTAGE_PEAK_AGREE})
        limited = entry.get("voltage_limited", {}).get(c["path"])
        if limited is not None and c["path"] == first:
            held.append({"controller": c["controller"], "path": c["path"], "predicted": limited, "measured": share,
                         "agree": abs(limited - share) <= VOLTAGE_SHARE_AGREE})
        there = next(iter(cases_for(results, against, c["controller"], c["path"])), None)
        if there is not None and "motors" in there:
            V, A = there["motors"]["max_voltage_V"], there["motors"]["max_current_A"]
            same.append({"controller": c["controller"], "path": c["path"], "V": got["max_voltage_V"], "against_V": V,
                         "A": got["max_current_A"], "against_A": A,
                         "agree": abs(got["max_voltage_V"] - V) <= VOLTAGE_PEAK_AGREE
                         and abs(got["max_current_A"] - A) <= VOLTAGE_CURRENT_AGREE})
    here = _effort_facts(done, results["paths"])
    there = _effort_facts([c for c in cases_for(results, against) if c["status"] == "complete"
                           and c["controller"] in {x["controller"] for x in done}], results["paths"])
    efforts = None
    if here and there:
        sums = {}
        for c in done:
            sums.setdefault(c["controller"], [0.0, 0.0])[0] += c["metrics"]["effort_m2_s3"]
            ref = next(iter(cases_for(results, against, c["controller"], c["path"])), None)
            sums[c["controller"]][1] += ref["metrics"]["effort_m2_s3"] if ref and ref["metrics"] else math.nan
        efforts = {"here": here, "there": there, "largest": max(abs(a / b - 1.0) for a, b in sums.values()),
                   "same_order": (here["least"], here["most"]) == (there["least"], there["most"]),
                   "ratio": here["most_m2_s3"] / here["least_m2_s3"],
                   "there_ratio": there["most_m2_s3"] / there["least_m2_s3"]}
    return {"plant": m["plant"], "inertia_share": m["plant"]["yaw_inertia_kg_m2"] / m["plant"]["no_slip_yaw_inertia_kg_m2"],
            "against": against, "reversing": reversing,
            "unreversing": [p for p in results["paths"] if p in rover and p not in reversing],
            "reversals": sorted({len(rover[p]["reversals"]) for p in reversing}),
            "holds": holds, "holds_exact": [r for r in holds if r["agree"]],
            "holds_off": [r for r in holds if not r["agree"]], "hold_tol_s": RETUNE_HOLD_TOL_S,
            "counts": counts, "counts_agree": [r for r in counts if r["agree"]],
            "counts_off": [r for r in counts if not r["agree"]], "within_share": COUNT_NOISE_SHARE_AGREE,
            "within_V": VOLTAGE_PEAK_AGREE, "within_A": VOLTAGE_CURRENT_AGREE, "within_held": VOLTAGE_SHARE_AGREE,
            "held": held, "held_agree": all(r["agree"] for r in held), "held_path": first,
            "first_count": counts[0] if counts else None,
            "same": same, "same_agree": [r for r in same if r["agree"]], "differ": [r for r in same if not r["agree"]],
            "efforts": efforts}


def rover5_section_facts(results):
    """The section on the motors against the integral controller's steering loop, and the retuning: the analysis
    (rover_cosim.rover5), the dynamic plant's error with the published and the retuned ω_n, the retuned gains."""
    f = results.get("rover5")
    if not f:
        return None
    integral = "IntegralController"
    label = integral + RETUNED
    out = {**f, "dynamic": None, "retuned_in": [x["name"] for x in results["scenarios"] if x.get("retuned")],
           "odometry_steering": (results.get("mechanisms") or {}).get("odometry_steering"),
           "method": _symbols(f["rule"]["method"]) if results.get("retuned") else None}
    if "dynamic" in [x["name"] for x in results["scenarios"]] and label in results.get("retuned", {}):
        here, ref = _worst_settled(results, "dynamic", label), _worst_settled(results, "dynamic", integral)
        if here is not None and ref:
            out["dynamic"] = {"published_m": ref, "retuned_m": here, "ratio": here / ref,
                              "friction_limited": here / ref > 1.0 / SAME, "lag_only": None}
            # without the friction (rover_cosim.mechanisms.motors, friction=False): the tracks' lag alone
            by_path = (results.get("mechanisms") or {}).get("motor_speedup", {}).get(integral)
            if by_path:
                lag = _worst_of(by_path, "lag_only_m")
                # the friction-free error (M2) predicts, against the error measured with the friction
                out["dynamic"]["lag_only"] = {"predicted_m": lag, "ratio": lag / ref, "within": AGREE,
                                              "k_p": next(iter(by_path.values()))["k_p"]}
    return out


def _symbols(text):
    """``text`` (rover_cosim.rover5's description of the rule) with the symbols spelt out in it written as symbols."""
    return (text.replace("omega*", "ω*").replace("omega_n", "ω_n").replace("zeta", "ζ").replace("alpha", "α")
            .replace("lambda", "λ").replace("theta", "θ").replace(" deg", "°"))
