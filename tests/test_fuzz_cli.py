"""Property: whatever values the options and --set take, the CLI answers in one line, never a traceback.

hypothesis generates the values of every option of `run`, `sweep`, `export`
and `plot` and of `--set`/`--grid` parameters (numbers at the edges of the
double range, non-finite values, text, the wrong type), and files `plot` reads.
Each invocation runs `rover_cosim.cli.main` in this process (runs and sweeps
still start their own simulation processes) and must:

* exit 0, 1 (a run that failed) or 2 (a usage error);
* on 1 or 2, print exactly one line on stderr, starting "rover-cosim";
* never print a traceback;
* leave nothing in its temporary folder, and write nothing where a refused
  command was asked to write.

Runs are bounded by ``--timeout``.  The examples are derandomized: every run of
the suite draws the same ones.
"""
import contextlib
import io
import math
import os
import shutil
import tempfile
from pathlib import Path

import pytest

import hypothesis  # noqa: E402  (the test extra has it)
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

#: More examples, drawn afresh: ROVER_FUZZ_EXAMPLES=500 ROVER_FUZZ_RANDOM=1 pytest tests/test_fuzz_cli.py
SETTINGS = settings(derandomize=not os.environ.get("ROVER_FUZZ_RANDOM"), deadline=None, database=None,
                    max_examples=int(os.environ.get("ROVER_FUZZ_EXAMPLES", "30")),
                    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

#: Numbers at the edges, as text: what a user (or a script) might type.
EDGE = ["0", "-0", "1", "-1", "0.5", "2", "1e-310", "5e-324", "1e-9", "1e308", "1.8e308", "-1e308", "1e12",
        "1e15", "nan", "-nan", "inf", "-inf", "NaN", "Infinity", "0x10", "1_000", " 1 ", "", "abc", "1e", "--",
        "9999999999999999999999", "2147483648", "-2147483649", "0.001", "0.0015", "53.746", "3"]
numbers = st.one_of(st.sampled_from(EDGE), st.sampled_from(EDGE),   # the edges twice as often
                    st.floats(allow_nan=True, allow_infinity=True).map(repr),
                    st.integers(min_value=-2 ** 40, max_value=2 ** 40).map(str))
small = st.sampled_from(["0.001", "0.01", "0.05", "0.1", "0.5", "0.0005"])

PLANT = ["b", "v_max", "x0", "y0", "theta0", "k_L", "k_R"]
CONTROLLER = ["omega_n", "zeta", "tau", "v_des", "k_p", "b", "v_max", "guidance", "law", "v_L0", "v_R0"]
targets = st.one_of(st.sampled_from([f"plant.{p}" for p in PLANT] + [f"controller.{p}" for p in CONTROLLER]),
                    st.sampled_from(["robot.b", "controller.nope", "plant", ".b", "plant.", "controller.tau.x"]))
sets = st.lists(st.tuples(targets, numbers).map(lambda t: f"{t[0]}={t[1]}"), max_size=3)
opt = st.none()  # an option left out


def maybe(strategy):
    return st.one_of(opt, strategy)


@pytest.fixture
def sandbox(tmp_path, monkeypatch):
    """A private temporary folder for the FMUs the CLI unpacks (checked empty after each call)."""
    return tmp_path


def _call(argv, tmp):
    """main(argv) with TMPDIR at ``tmp/t``; return (code, stderr)."""
    from rover_cosim.cli import main

    tmpdir = tmp / "t"
    tmpdir.mkdir(exist_ok=True)
    saved = tempfile.tempdir
    tempfile.tempdir = str(tmpdir)
    err, out = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            code = main([str(a) for a in argv])
    finally:
        tempfile.tempdir = saved
    left = sorted(p.name for p in tmpdir.iterdir())
    shutil.rmtree(tmpdir)
    return code, err.getvalue(), left


def _check(code, err, left, argv):
    assert code in (0, 1, 2), (argv, code, err)
    assert "Traceback" not in err, (argv, err)
    if code != 0:
        lines = [line for line in err.strip().splitlines() if line.strip()]
        last = [line for line in lines if line.startswith("rover-cosim")]
        assert len(last) == 1 and lines[-1] == last[0], (argv, err)
        notes = [line for line in lines if line not in last]
        assert all(line.startswith(("note:", "building ")) for line in notes), (argv, err)
    assert left == [], (argv, left)


def _flags(pairs):
    argv = []
    for flag, value in pairs:
        if value is not None:
            argv += [flag, value]
    return argv


@SETTINGS
@given(path=maybe(st.sampled_from(["I", "II", "III", "IV", "i", ""])), time_scale=maybe(st.one_of(numbers, st.just("auto"))),
       guidance=maybe(st.sampled_from(["paper", "tracking", "pid"])), start=maybe(st.sampled_from(["rest", "moving"])),
       stop=maybe(st.one_of(numbers, small)), step=maybe(st.one_of(numbers, small)),
       interval=maybe(st.one_of(numbers, small)), algorithm=maybe(st.sampled_from(["jacobi", "newton"])),
       unpack=maybe(numbers), sets_=sets, out=maybe(st.sampled_from(["r.csv", "r.json", "adir", "missing/deeper/r.csv",
                                                                      "afile/r.csv", "/dev/null", "new/r.csv"])))
def test_run(fmu_dir, sandbox, path, time_scale, guidance, start, stop, step, interval, algorithm, unpack, sets_, out):
    tmp = Path(tempfile.mkdtemp(dir=sandbox))
    (tmp / "adir").mkdir()
    (tmp / "afile").write_text("not a folder")
    argv = ["run", "--plant", fmu_dir / "RoverPlant.fmu", "--controller", fmu_dir / "IntegralController.fmu",
            "--timeout", "2", *_flags([("--path", path), ("--time-scale", time_scale), ("--guidance", guidance),
                                       ("--start", start), ("--stop-time", stop), ("--step", step),
                                       ("--output-interval", interval), ("--algorithm", algorithm),
                                       ("--unpack-limit", unpack)])]
    for item in sets_:
        argv += ["--set", item]
    target = None
    if out is not None:
        target = Path(out) if out.startswith("/") else tmp / out
        argv += ["--out", target]
    before = sorted(p.relative_to(tmp) for p in tmp.rglob("*"))
    code, err, left = _call(argv, tmp)
    _check(code, err, left, argv)
    if code == 2:
        assert sorted(p.relative_to(tmp) for p in tmp.rglob("*") if p.name != "t") == before, (argv, err)
    if out == "/dev/null":
        assert Path("/dev/null").is_char_device()


@SETTINGS
@given(paths=st.sampled_from(["I", "I,II", "II,II", "IV", "", "I,"]),
       grid=st.lists(st.tuples(targets, st.lists(numbers, min_size=1, max_size=3)).map(
           lambda t: f"{t[0]}={','.join(t[1])}"), max_size=2),
       workers=maybe(st.sampled_from(["0", "-1", "1", "2", "x", "1.5", "100000000000"])),
       stop=maybe(st.one_of(small, numbers)), step=maybe(st.one_of(small, numbers)), sets_=sets,
       timeout=st.sampled_from(["2", "0", "nan", "-1"]))
def test_sweep(fmu_dir, sandbox, paths, grid, workers, stop, step, sets_, timeout):
    tmp = Path(tempfile.mkdtemp(dir=sandbox))
    argv = ["sweep", "--plant", fmu_dir / "RoverPlant.fmu", "--controller", fmu_dir / "IntegralController.fmu",
            "--path", paths, "--no-plots", "--timeout", timeout, "--stop-time", stop or "0.05", "--out", tmp / "s",
            *_flags([("--workers", workers), ("--step", step)])]
    for item in grid:
        argv += ["--grid", item]
    for item in sets_:
        argv += ["--set", item]
    code, err, left = _call(argv, tmp)
    _check(code, err, left, argv)
    if code == 2:
        assert not (tmp / "s").exists(), (argv, err)


@SETTINGS
@given(fmt=st.sampled_from(["osp", "ssp", "fmu", ""]), out=st.sampled_from(["x.ssp", "x", "osp-dir", "afile", "x.ssp/y"]),
       stop=maybe(st.one_of(small, numbers)), step=maybe(st.one_of(small, numbers)),
       algorithm=maybe(st.sampled_from(["jacobi", "gauss-seidel"])), interval=maybe(small), sets_=sets)
def test_export(fmu_dir, sandbox, fmt, out, stop, step, algorithm, interval, sets_):
    tmp = Path(tempfile.mkdtemp(dir=sandbox))
    (tmp / "afile").write_text("not a folder")
    argv = ["export", "--format", fmt, "--out", tmp / out, "--plant", fmu_dir / "RoverPlant.fmu",
            "--controller", fmu_dir / "IntegralController.fmu", "--trajectory", fmu_dir / "TrajectorySource.fmu",
            *_flags([("--stop-time", stop), ("--step", step), ("--algorithm", algorithm),
                     ("--output-interval", interval)])]
    for item in sets_:
        argv += ["--set", item]
    before = sorted(p.relative_to(tmp) for p in tmp.rglob("*"))
    code, err, left = _call(argv, tmp)
    _check(code, err, left, argv)
    if code == 2:
        assert sorted(p.relative_to(tmp) for p in tmp.rglob("*") if p.name != "t") == before, (argv, err)


CELLS = ["0", "1", "-1", "nan", "inf", "1e300", "-1e300", "x", "", '"q"', "1,2", "0.5"]


@pytest.fixture(scope="module")
def good_run(fmu_dir, tmp_path_factory):
    from rover_cosim.cli import main

    out = tmp_path_factory.mktemp("good") / "r.csv"
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["run", "--plant", str(fmu_dir / "RoverPlant.fmu"), "--controller",
                     str(fmu_dir / "IntegralController.fmu"), "--stop-time", "1", "--out", str(out)]) == 0
    return out


@SETTINGS
@given(damage=st.sampled_from(["none", "cell", "row", "header", "sidecar-field", "sidecar-json", "no-sidecar"]),
       cell=st.sampled_from(CELLS), row=st.integers(min_value=0, max_value=50),
       field=st.sampled_from(["path", "guidance", "metrics", "parameters", "law", "status", "time_scale"]),
       value=st.sampled_from(['"../../x"', '"IV"', "[1, 2]", "null", '"1e999"', "NaN", "{}", '"a\\nb"', "-1",
                              '"$\\\\frac{a}{b}$"']),
       fmt=maybe(st.sampled_from(["png", "svg", "pdf", "bmp"])), dpi=maybe(st.one_of(numbers, st.just("100"))),
       path=maybe(st.sampled_from(["I", "II", "III", "IV"])))
def test_plot(good_run, sandbox, damage, cell, row, field, value, fmt, dpi, path):
    import json

    tmp = Path(tempfile.mkdtemp(dir=sandbox))
    csv_path = tmp / "r.csv"
    lines = good_run.read_text().splitlines()
    meta = json.loads(good_run.with_suffix(".json").read_text())
    if damage == "cell":
        fields = lines[1 + row].split(",")
        fields[row % len(fields)] = cell
        lines[1 + row] = ",".join(fields)
    elif damage == "row":
        lines[1 + row] = cell
    elif damage == "header":
        lines[0] = lines[0].replace('"x"', cell or '""')
    csv_path.write_text("\n".join(lines) + "\n")
    if damage == "sidecar-json":
        csv_path.with_suffix(".json").write_text(value)
    elif damage != "no-sidecar":
        text = json.dumps(meta)
        if damage == "sidecar-field":
            meta_obj = json.loads(text)
            meta_obj[field] = json.loads(value) if value not in ("NaN",) else math.nan
            text = json.dumps(meta_obj)
        csv_path.with_suffix(".json").write_text(text)
    argv = ["plot", csv_path, "--out", tmp / "figs", *_flags([("--format", fmt), ("--dpi", dpi), ("--path", path)])]
    code, err, left = _call(argv, tmp)
    _check(code, err, left, argv)
    if code == 2:
        assert not (tmp / "figs").exists() or not any((tmp / "figs").iterdir()), (argv, err)
    for p in tmp.rglob("*"):
        assert p.resolve().is_relative_to(tmp.resolve()), p


def _as_number(text):
    try:
        return float(text)
    except ValueError:
        return None


EDGE_NUMBERS = sorted({v for v in map(_as_number, EDGE) if v is not None} | {math.nan}, key=repr)


@pytest.mark.parametrize("field", ["time_scale", "stop_time", "step", "output_interval"])
def test_every_edge_value_of_every_run_option_is_a_config_error_or_runs(fmu_dir, field):
    """Exhaustively, through the Python API: prepare() either accepts a value or raises ConfigError."""
    from rover_cosim.scenario import ConfigError, RunConfig, prepare

    fmus = {"plant": fmu_dir / "RoverPlant.fmu", "controller": fmu_dir / "IntegralController.fmu"}
    for value in EDGE_NUMBERS:
        for extra in ({}, {"stop_time": 1.0}):
            try:
                prepare(RunConfig(**{**extra, field: value}, **fmus))
            except ConfigError:
                pass


@pytest.mark.parametrize("target", [f"plant.{p}" for p in PLANT] + [f"controller.{p}" for p in CONTROLLER])
def test_every_edge_value_of_every_parameter_is_a_config_error_or_runs(fmu_dir, target):
    from rover_cosim.scenario import ConfigError, RunConfig, prepare

    fmus = {"plant": fmu_dir / "RoverPlant.fmu", "controller": fmu_dir / "IntegralController.fmu"}
    for value in EDGE_NUMBERS:
        for extra in ({}, {"stop_time": 1.0}, {"time_scale": 1.0, "stop_time": 1.0}):
            try:
                prepare(RunConfig(**extra, sets={target: value}, **fmus))
            except ConfigError:
                pass
