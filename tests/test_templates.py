"""The reports' templates (rover_cosim.templating, system/templates/): numbers come from the context, never
from the template; a missing value is an error; the formats; the templates ship with the package.

The committed docs/reproduction/REPRODUCTION.md and docs/benchmark/BENCHMARK.md are the oracles for the output
itself: tests/test_report.py and tests/test_benchmark.py check that each equals render_markdown(committed
results.json), byte for byte.
"""
import ast
import copy
import json
import re
import sys
from importlib import resources
from pathlib import Path

import jinja2
import jinja2.meta
import pytest

from rover_cosim import benchmark_report, report, templating

REPO = Path(__file__).resolve().parents[1]
TEMPLATES = REPO / "system" / "templates"
COMMITTED = REPO / "docs" / "reproduction"

#: A number in the text: digits not glued to a name before them (z1, u2, atan2 and DOP853 are names).
NUMBER = re.compile(r"(?<!\w)\.?\d+(?:\.\d+)?(?:e-?\d+)?")
#: The only numbers a template may hold, each with where it comes from.  Every measured or computed value
#: comes from the context through a format filter; these are references, definitions and the mathematics.
ALLOWED_IN_EVERY_TEMPLATE = [
    (r"Figs?\. \d+(?:-\d+)?(?:(?:, | and )\d+(?:-\d+)?)*", "figure numbers"),
    (r"eq\. \(?\d+\)?(?:-\(?\d+\)?)?(?:(?:, | and )\d+)*", "equation numbers"),
    (r"^\d+\. ", "a numbered list"),
    (r"FMI 2\.0|Rover 5", "names: the standard, the robot"),
]
#: What one template may hold beyond ALLOWED_IN_EVERY_TEMPLATE.
ALLOWED = {
    "REPRODUCTION.md.j2": [
        # references into the paper and into the page itself
        (r"Section 4|Table 1|\[2\]|point \d", "the paper's section, table and reference [2]; the page's own points"),
        # the paper's claim, as it states it, and the bound the report reads it as (the value is in the context)
        (r"\(10\^-6 or 10\^-5\)|\"order 10\^-5\"|10\^-4\.5 m|order 1e-6 or 1e-5|order 1e-5 to 1e-6 m|not 1e-5 m",
         "the paper's headline claim"),
        (r"\(1 km/h\)", "the paper's wheel limit in its own unit (the m/s value is in the context)"),
        (r"at s = 1|2 m in amplitude", "the printed paths: time scale 1, amplitude 2 m (eq. 22-24)"),
        # the mathematics of the argument
        (r"2 v_max / b|\(v_L \+ v_R\)/2 = 0|2ζω_n|\(u1 − u2\)/2|ω_n² b/2|\(−π/2, π/2\)|bω/2", "formulas"),
        (r"[vθ] [=>] 0|pass(?:es|ed) 0|v_des = 0", "zero, in the argument (at rest, heading 0, the gap passes 0)"),
        # facts of other commands, stated as text
        (r"rtol 1e-11", "rover_cosim.reference.simulate_reference's default tolerance"),
        (r"h = 2, 1 and 0\.5 ms", "the steps `python -m rover_cosim.convergence` runs by default"),
        (r"1e-7 m and 4 m", "an illustration of the error axis' range"),
        # the section "On a real Rover 5"
        (r"#[\w-]*rover-5[\w-]*", "links to headings that name the Rover 5"),
    ],
    "BENCHMARK.md.j2": [
        # references: the paper's table and its references [2]-[4], with the years of the papers cited
        (r"Table 1|ref\. \[[2-4]\]|et al\. (?:1990|2006)", "the paper's Table 1, references [2]-[4] and their years"),
        (r"#[\w-]*rover-5[\w-]*", "links to headings that name the Rover 5"),
        # the mathematics of the mechanisms (rover_cosim.mechanisms, rover_cosim.rover5)
        (r"\(h/2\)|h/2|\(v_R − v_L\)/2|b\|ω_r\|/2|\(T_s − h\)/2|T_s/2|2\(√\(1 \+ ζ²\) − ζ\)|\(1 \+ τ k_p\)|2ζω_n",
         "formulas: the hold's delay, the wheel speeds, the stability bound, the steady error, the loop"),
        (r"\(1/τ \+ k_p\)|\(1/τ|\(h → 0\)", "formulas of rover_cosim.mechanisms.integral_sampling: the speed loop's gain on "
         "its own speed, the law without sampling"),
        (r"1 − √\(H/A\)", "the formula of rover_cosim.mechanisms.held_pose: the share of a held pose's steps at the limit"),
        (r"r dφ/[24]|1 − √\(H_V/A_V\)", "the formulas of rover_cosim.mechanisms.odometry_motors: half and a quarter of a "
         "count, the share of steps at the battery's limit"),
        (r"only 1/|1/s", "1/χ of each turn; the unit 1/s"),
        (r"atan\(k_y e_y\) = 0|T_m = 1", "the sliding surface held at 0; the kinematic plant's unit motor"),
        (r"k = 1 along the track and 2 across it",
         "the homogeneity exponents of the laws' disturbance-to-error transfer (rover_cosim.mechanisms.motors)"),
        (r"; 0 when e never|gain k < 1", "the definitions: the tube time is 0 for a run that never leaves it; k < 1"),
        # facts of the code and of the tests, stated as text
        (r"`anti_windup = 1`", "the sliding-mode FMU's parameter value for conditional integration (the old rule)"),
        (r"RMS error below 0\.1 mm", "the bound tests/test_mechanisms.py asserts without the wheel limit"),
        # the mechanisms of rover_cosim.mechanisms.tight_laws and .bias_start (scenarios tight, bias)
        (r"\(v_max [+−] v_R\)/2|\(v_max − v_R\)/b|1/b|b\|ω\|/2|2\(2 v_max\)²/h|1/h|1/\(ζω_n\)|\(b²ω_n²/\(2h\)\)",
         "formulas: the robot's motion with the outer wheel clipped, one reversal's effort, the steering loop's"),
        (r"= 0 for|re-initialised to 0", "a gain set to zero; the sliding surface reset to zero"),
        # the mechanisms of rover_cosim.mechanisms.step_loss (scenario h20)
        (r"\|p_d\(t\) − p_d\(0\)\||at most 2 v_max", "formulas: the path's distance from its start; a step's largest change"),
        # the mechanisms of rover_cosim.mechanisms.efforts (scenarios offset, noise)
        (r"\(ω_n² b/2\) δ|2ζ\|W_c\||_\(k\+1\)", "formulas: the steering loop's gain on δ, the pivot's release, the "
         "next step's index"),
        (r"K v T_s²/√720|r dφ/√12|to be 1\b", "the formulas of rover_cosim.mechanisms.odometry_rms: the sawtooth's "
         "ripple, a uniform fraction's RMS; a ratio predicted to be 1"),
        (r"v \(\(1 − f_c\) T_s − h\)/2|\(m − n\)/K_x", "the formulas of rover_cosim.mechanisms.odometry_rms: the "
         "PID's lead with its commands at the limit (Q6), Kanayama's mean error seen with a centre raised (Q7)"),
    ],
}
#: A format spec passed to a filter (fmt(".5f"), pct(".2f"), ms(".0f")).
FORMAT_SPEC = re.compile(r"#?\d*(?:\.\d+)?[efg]")


def _templates():
    return sorted(p.name for p in TEMPLATES.glob("*.j2"))


@pytest.fixture(scope="module")
def committed():
    return json.loads((COMMITTED / report.RESULTS_NAME).read_text())


def _numbers_left(text, template="REPRODUCTION.md.j2"):
    """The numbers of ``text`` that are not in a phrase ``template`` may hold."""
    for pattern, _ in ALLOWED_IN_EVERY_TEMPLATE + ALLOWED.get(template, []):
        # the whole number: "v = 0" is not "v = 0.5"; ^ is the start of a line
        text = re.sub(rf"(?:{pattern})(?!\.?\d)", " ", text, flags=re.MULTILINE)
    return NUMBER.findall(text)


@pytest.mark.parametrize("name", _templates())
def test_template_types_no_number_of_its_own(name):
    """Every number on the page comes from the context: none in the template's text, none in its logic."""
    source = (TEMPLATES / name).read_text(encoding="utf-8")
    problems = []
    for lineno, kind, value in templating.ENVIRONMENT.lex(source):
        if kind in ("integer", "float"):
            problems.append(f"line {lineno}: {value} in an expression (compute it in Python, give it a name)")
            continue
        if kind == "string":
            value = ast.literal_eval(value)   # the lexer gives the literal as written, quotes and all
            if FORMAT_SPEC.fullmatch(value):
                continue
        if kind in ("data", "string") and _numbers_left(value, name):
            problems.append(f"line {lineno}: {_numbers_left(value, name)} in {value.strip()[:80]!r}...")
    assert not problems, f"{name}: numbers that do not come from the context:\n" + "\n".join(problems)


def test_the_number_check_finds_a_typed_number():
    """The check above is not empty: a sentence with a number typed in, or a number in the logic, is caught."""
    assert _numbers_left("the corrected law overshoots by 4.60 % at t = 43.99 ms") == ["4.60", "43.99"]
    assert _numbers_left("max |z1| = 2e-5 m, see Fig. 9 and eq. (20)-(21), rtol 1e-11") == ["2e-5"]
    assert _numbers_left("v_des = 0.01 m/s, v = 0, Figs. 9-10.5") == ["0.01", "10.5"]
    kinds = [kind for _, kind, _ in templating.ENVIRONMENT.lex("{% if x > 0.5 %}{{ y[1] }}{% endif %}")]
    assert "float" in kinds and "integer" in kinds


@pytest.mark.parametrize("written, typed", [
    ('{{ corrected.overshoot | pct(".2f") }}', "4.60 %"),
    ('{{ table1.v_des | g }} m/s is a constant', "0.01 m/s is a constant"),
    ('{{ feasibility_margin | pct(".0f") }} of v_max is', "90 % of v_max is"),
    ("rows ({{ sampling(sampling_groups) }}). The", "rows (every 27th step). The"),
    ("{% if literal_law %}", "{% if literal_law and literal_law.max_saturated_fraction > 0.5 %}"),
])
def test_the_number_check_finds_a_number_typed_into_the_template(written, typed, tmp_path, monkeypatch):
    """REPRODUCTION.md.j2 with one value typed in where the context gave it: the check above fails."""
    source = (TEMPLATES / report.TEMPLATE_NAME).read_text(encoding="utf-8")
    assert source.count(written) >= 1, f"the template no longer has {written!r}: update this test"
    (tmp_path / report.TEMPLATE_NAME).write_text(source.replace(written, typed, 1), encoding="utf-8")
    monkeypatch.setattr(sys.modules[__name__], "TEMPLATES", tmp_path)
    with pytest.raises(AssertionError, match="numbers that do not come from the context"):
        test_template_types_no_number_of_its_own(report.TEMPLATE_NAME)


@pytest.mark.parametrize("written, typed", [
    ("{{ feasibility_margin | pct(\".0f\") }} of the Rover 5's limit", "90 % of the Rover 5's limit"),
    ("within {{ w.deviation | pct(\".2g\") }}: {{ listed(w.worst, predicted) }}", "within 0.026 %: {{ listed(w.worst, predicted) }}"),
    ("sampled at {{ d.noise_rate_khz | g }} kHz", "sampled at 1 kHz"),
    ("h = {{ default_step_s | ms }} unless", "h = 1 ms unless"),
    ("{% if f.last_ratio is not none %}", "{% if f.last_ratio is not none and f.last_ratio > 1.1 %}"),
    ("with counts {{ h.fine_counts }} times finer", "with counts 100 times finer"),
    ("reach ({{ h.battery_out_of_reach_V | g }} V)", "reach (14.4 V)"),
    ("within {{ h.within | points }} percentage points", "within 1.5 percentage points"),
    ("of the {{ h.steps_per_hold }} in a hold", "of the 10 in a hold"),
])
def test_the_number_check_finds_a_number_typed_into_the_benchmark_template(written, typed, tmp_path, monkeypatch):
    """BENCHMARK.md.j2 with one value typed in where the context gave it: the check above fails."""
    name = benchmark_report.TEMPLATE_NAME
    source = (TEMPLATES / name).read_text(encoding="utf-8")
    assert source.count(written) >= 1, f"the template no longer has {written!r}: update this test"
    (tmp_path / name).write_text(source.replace(written, typed, 1), encoding="utf-8")
    monkeypatch.setattr(sys.modules[__name__], "TEMPLATES", tmp_path)
    with pytest.raises(AssertionError, match="numbers that do not come from the context"):
        test_template_types_no_number_of_its_own(name)


@pytest.fixture(scope="module")
def committed_benchmark():
    return json.loads((REPO / "docs" / "benchmark" / "results.json").read_text())


def test_benchmark_template_reads_exactly_the_context(committed_benchmark):
    """The names BENCHMARK.md.j2 reads are the keys of benchmark_report.markdown_context: none missing, none unused."""
    source = (TEMPLATES / benchmark_report.TEMPLATE_NAME).read_text(encoding="utf-8")
    tree = templating.ENVIRONMENT.parse(source)
    # Jinja counts a name {% set %} in a branch of a macro as read from the context too: those are the template's own
    local = {n.name for a in tree.find_all((jinja2.nodes.Assign, jinja2.nodes.AssignBlock))
             for n in [a.target, *a.target.find_all(jinja2.nodes.Name)] if isinstance(n, jinja2.nodes.Name)}
    read = jinja2.meta.find_undeclared_variables(tree) - local
    given = set(benchmark_report.markdown_context(committed_benchmark))
    assert not local & given, f"the template sets names the context gives: {sorted(local & given)}"
    assert read == given, f"read but not given: {sorted(read - given)}; given but not read: {sorted(given - read)}"


def _case(results, scenario, controller, path):
    return next(c for c in results["cases"] if (c["scenario"], c["controller"], c["path"]) == (scenario, controller, path))


@pytest.mark.parametrize("where, remove, missing", [
    ("the settings", lambda r: r["settings"].pop("trace_bins"), "trace_bins"),
    ("a path's lap", lambda r: r["path_facts"]["II"].pop("period_s"), "period_s"),
    ("a table cell", lambda r: _case(r, "bias", "PIDController", "III")["metrics"].pop("effort_m2_s3"), "effort_m2_s3"),
    ("a motor cell", lambda r: _case(r, "dynamic", "PIDController", "II")["motors"].pop("max_current_A"),
     "max_current_A"),
    ("a mechanism", lambda r: r["mechanisms"]["integral_offset"].pop("k_p"), "k_p"),
    ("the stability bound", lambda r: r["mechanisms"]["integral_steering"].pop("zeta"), "zeta"),
    ("the noise's drift", lambda r: r["mechanisms"]["integral_noise"].pop("tau"), "tau"),
    ("the odometry", lambda r: r["rover5"]["odometry"].pop("count_m"), "count_m"),
    ("the motors' analysis", lambda r: r["rover5"]["paper"].pop("phase_margin_deg"), "phase_margin_deg"),
    ("the held pose's wheel limit", lambda r: [c["metrics"].pop("v_max_m_s") for c in r["cases"]
                                              if c["scenario"] == "odometry"], "v_max_m_s"),
])
def test_a_value_missing_from_the_benchmark_results_is_an_error(committed_benchmark, where, remove, missing):
    from rover_cosim import benchmark

    results = copy.deepcopy(committed_benchmark)
    remove(results)
    with pytest.raises((jinja2.UndefinedError, KeyError), match=missing):
        benchmark.render_markdown(results)


def test_reproduction_template_reads_exactly_the_context(committed):
    """The names the template reads are the keys of markdown_context: none missing, none unused."""
    source = (TEMPLATES / report.TEMPLATE_NAME).read_text(encoding="utf-8")
    read = jinja2.meta.find_undeclared_variables(templating.ENVIRONMENT.parse(source))
    given = set(report.markdown_context(committed))
    assert read == given, f"read but not given: {sorted(read - given)}; given but not read: {sorted(given - read)}"


# -- a missing value is an error ---------------------------------------------------------------------

@pytest.mark.parametrize("where, remove, missing", [
    ("a row of (c)", lambda r: report.rows_for(r, "II", "c")[0].pop("max_wheel_speed_m_s"), "max_wheel_speed_m_s"),
    ("a row of (a)", lambda r: report.rows_for(r, "I", "a")[0].pop("target_travel_m"), "target_travel_m"),
    ("the law's facts", lambda r: r["law"]["corrected"].pop("overshoot"), "overshoot"),
    ("a path's facts", lambda r: r["paper"]["III"].pop("period_s"), "period_s"),
    ("the plant", lambda r: r["plant"].pop("b"), "b"),
])
def test_a_value_missing_from_the_results_is_an_error(committed, where, remove, missing):
    results = copy.deepcopy(committed)
    remove(results)
    with pytest.raises(jinja2.UndefinedError, match=rf"no attribute '{missing}'"):
        report.render_markdown(results)


#: Row keys that REPRODUCTION.md may do without: recorded only when the rows are every step, or by newer
#: versions; without them the page says less (tests/test_report.py checks the sentences that use them).
OPTIONAL_ROW_KEYS = {"heading_reversals", "gap_sign_changes_s", "spin_fraction", "saturation_is_spinning",
                     "error_axis_sides", "row_stride"}


def test_a_missing_row_value_never_changes_the_page_silently(committed):
    """Each row key removed from every row: the page is refused, or the key is not on it (the page is the same)."""
    expected = (COMMITTED / report.REPORT_NAME).read_text()
    used, unused = [], []
    for key in sorted(set(committed["cases"][0]) - OPTIONAL_ROW_KEYS):
        results = copy.deepcopy(committed)
        for r in results["cases"]:
            r.pop(key)
        try:
            text = report.render_markdown(results)
        except (jinja2.UndefinedError, KeyError):
            used.append(key)
            continue
        assert text == expected, f"without {key!r} in the rows the page changed instead of being refused"
        unused.append(key)
    assert {"max_abs_z1_m", "max_error_m", "saturated_fraction", "claim_holds", "command"} <= set(used), used


def test_strict_environment():
    env = templating.ENVIRONMENT
    with pytest.raises(jinja2.UndefinedError, match="'x' is undefined"):
        env.from_string("a {{ x }} b").render()
    with pytest.raises(jinja2.UndefinedError):
        env.from_string("{% if x %}yes{% endif %}").render()
    with pytest.raises(jinja2.UndefinedError, match="'x' is undefined"):
        env.from_string("{{ x | fmt('.5f') }}").render()
    with pytest.raises(jinja2.UndefinedError, match="no attribute 'y'"):
        env.from_string("{{ r.y | m }}").render(r={})
    # an inline if without else prints Jinja's (non-strict) undefined when false: refused too; write `else ""`
    with pytest.raises(jinja2.UndefinedError, match="no else section"):
        env.from_string("{{ 's' if n }}").render(n=False)
    assert env.from_string("{{ 's' if n else '' }}").render(n=False) == ""
    for value in (0.1, True, None):
        with pytest.raises(TypeError, match="printed without a format"):
            env.from_string("{{ v }}").render(v=value)
    assert env.from_string("{{ n }} {{ s }} {{ v | g }}").render(n=3, s="text", v=0.1) == "3 text 0.1"
    # Markdown is not escaped; a {% %} line leaves no line; +%} keeps the line break; the last one is kept
    assert env.from_string("a <b> & c\n{% if t %}\nx {% if t %}y{% endif +%}\nz\n{% endif %}\n").render(t=1) == \
        "a <b> & c\nx y\nz\n"


# -- the formats ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("name, args, expected", [
    ("m", (4.0,), "4.00 m"), ("m", (0.01,), "0.0100 m"), ("m", (0.00999,), "9.99e-03 m"),
    ("m", (6.22e-15,), "6.22e-15 m"),
    ("pct", (0.987,), "98.7 %"), ("pct", (0.0,), "0.0 %"), ("pct", (0.046, ".2f"), "4.60 %"),
    ("pct", (0.9, ".0f"), "90 %"),
    ("yes", (True,), "**yes**"), ("yes", (0.5,), "**yes**"), ("yes", (False,), "no"), ("yes", (0.0,), "no"),
    ("g", (0.27778,), "0.27778"), ("g", (1.0,), "1"), ("g", (53.746,), "53.746"),
    ("fmt", (0.25, ".5f"), "0.25000"), ("fmt", (10 ** -4.5, ".3g"), "3.16e-05"),
    ("ms", (0.001,), "1 ms"), ("ms", (0.043987, ".2f"), "43.99 ms"), ("ms", (0.005, ".0f"), "5 ms"),
    ("and_list", ([],), ""), ("and_list", ([8],), "8"), ("and_list", ([6, 8],), "6 and 8"),
    ("and_list", (["8", 13, 22],), "8, 13 and 22"),
    ("plural", ([1],), ""), ("plural", ([1, 2],), "s"), ("plural", (3,), "s"),
    ("mm", (0.005,), "5"), ("mm", (0.0117, ".1f"), "11.7"), ("cm", (0.01,), "1"), ("cm", (0.0005, ".2f"), "0.05"),
    ("share", (0.0,), "0.0 %"), ("share", (0.0004,), "< 0.1 %"), ("share", (0.0005,), "0.1 %"),
    ("share", (0.496,), "49.6 %"), ("points", (0.016,), "1.6"), ("points", (0.0125, ".2f"), "1.25"),
    ("times", (1.8125,), "1.81×"), ("times", (143.2,), "143×"), ("times", (1100.0,), "1.1e+03×"),
    ("times_all", ([4.99, 5.0, 143.2, 0.0654],), ["4.99×", "5.00×", "143×", "0.0654×"]),
    ("times_all", ([5.0e5, 19.9],), ["5.00e+05×", "1.99e+01×"]), ("times_all", ([],), []),
    ("capital", ("my controller",), "My controller"), ("capital", ("PID (retuned)",), "PID (retuned)"),
    ("repr", (20.0,), "20.0"), ("repr", (0.01,), "0.01"), ("repr", (300,), "300"),
])
def test_formats(name, args, expected):
    assert templating.FILTERS[name](*args) == expected, (name, args)


# -- the templates ship with the package -----------------------------------------------------------------

def test_templates_are_package_data():
    """pyproject.toml's package data takes every template, and the package reads them through importlib.resources."""
    tomllib = pytest.importorskip("tomllib", reason="tomllib (Python 3.11+) reads pyproject.toml")
    setup = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    root = REPO / setup["package-dir"]["rover_cosim"]
    shipped = {p for pattern in setup["package-data"]["rover_cosim"] for p in root.glob(pattern)}
    missing = set(TEMPLATES.glob("*")) - shipped
    assert not missing, f"templates not in the package data: {sorted(p.name for p in missing)}"
    assert "jinja2" in " ".join(tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["dependencies"])
    for name in _templates():
        assert resources.files("rover_cosim").joinpath(templating.TEMPLATES, name).is_file(), name
    with pytest.raises(jinja2.TemplateNotFound):
        templating.render("NO-SUCH.md.j2", {})


def test_the_benchmark_page_follows_results_unlike_the_committed_ones(committed_benchmark):
    """Sentences the committed page does not have: a failed run, an FMU of the user's (named by its label)."""
    from rover_cosim import benchmark

    results = copy.deepcopy(committed_benchmark)
    results["controllers"].append("my_law")
    for c in list(results["cases"]):
        if c["controller"] == "PIDController" and c["scenario"] == "nominal":
            results["cases"].append({**copy.deepcopy(c), "controller": "my_law"})
    for c in results["cases"]:
        if c["controller"] == "my_law" and c["path"] == "II":
            c.update(status="failed", reason="the FMU failed in fmi2DoStep", metrics=None)
    results["rankings"] = {s["name"]: benchmark.ranking(results, s["name"]) for s in results["scenarios"]}
    text = benchmark.render_markdown(results)
    nominal = text.split("\n## nominal\n", 1)[1].split("\n## ", 1)[0]
    assert "My_law ranks after the others: 1 of its 3 runs failed (reasons below)." in nominal, nominal[:2000]
    assert "| 5 | my_law | " in nominal and " / failed / " in nominal and "| 1 of 3 |" in nominal
    assert "| my_law | an FMU given to `rover-cosim benchmark --controller` |" in text
    assert "- nominal, my_law, path II: the FMU failed in fmi2DoStep" in text
    assert "None: all" not in text
    assert "| [nominal](#nominal) | RMS error after 20 s | Sliding mode (4.61e-08 m) | " in text
    assert "| my_law (1 failed) |" in text
