"""Environment faults are one line (issue 17, property 11).

A read-only working directory, a malformed $CC, no $HOME, an unusable TMPDIR, a
read-only or full build/fmus, an unwritable MPLCONFIGDIR, the C locale with
non-ASCII paths, an FMU file that cannot be read: each gives at most one
``rover-cosim:`` line (and the notes a run prints anyway), never a traceback.

As root, file modes do not stop a process; the tests that need them run the
command without CAP_DAC_OVERRIDE (``setpriv``), and those that need a read-only or
small file system mount one in a private mount namespace (``unshare -m``); each
skips, saying why, where that is not permitted.
"""
import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from hostile import PATIENCE, as_user, cli, dac_drop_works, error_line, fmu_args, needs_modes, needs_mounts, run_argv


@pytest.fixture
def work(tmp_path):
    folder = tmp_path / "work"
    folder.mkdir()
    return folder


def _read_only(folder):
    folder.chmod(0o555)
    return folder


def _no_traceback(p, code=0):
    assert p.returncode == code, (p.returncode, p.stderr[-3000:])
    assert "Traceback" not in p.stderr, p.stderr


# -- the working directory and build/fmus -------------------------------------------------------------


@needs_modes
def test_a_read_only_working_directory_that_needs_the_fmus_built(work):
    """`rover-cosim run` in a folder it cannot write: the default FMUs cannot be built there."""
    _read_only(work)
    p = run_argv(as_user("run", "--stop-time", "0.01"), cwd=work)
    error_line(p, 1, "cannot create or open the folder build", "Permission denied",
               f"no permission to write in {work}")


@needs_modes
def test_a_read_only_build_folder_with_a_stale_fmu(work, fmu_dir):
    fmus = work / "build" / "fmus"
    fmus.mkdir(parents=True)
    shutil.copy(fmu_dir / "RoverPlant.fmu", fmus)
    (fmus / "IntegralController.fmu").write_bytes(b"an older build")
    _read_only(fmus)
    p = run_argv(as_user("run", "--stop-time", "0.01"), cwd=work)
    error_line(p, 1, "building IntegralController failed", "cannot write build/fmus/IntegralController.fmu",
               "Permission denied")
    assert (fmus / "IntegralController.fmu").read_bytes() == b"an older build"


@needs_mounts
@pytest.mark.parametrize("mount, fragment", [("size=100k", "is full"), ("nr_inodes=2", "has no free inodes")],
                         ids=["full", "no inodes"])
def test_a_full_build_folder(work, mount, fragment):
    script = textwrap.dedent(f"""\
        mkdir -p build/fmus && mount -t tmpfs -o {mount} tmpfs build/fmus || exit 99
        "$PY" -m rover_cosim.cli run --stop-time 0.01
        """)
    p = subprocess.run(["unshare", "-m", "sh", "-c", script], cwd=work, capture_output=True, text=True,
                       timeout=PATIENCE, env={**os.environ, "PY": sys.executable})
    if p.returncode == 99:
        pytest.skip("mounting a tmpfs is not permitted here")
    error_line(p, 1, "building", "No space left on device", fragment)


@needs_mounts
def test_a_read_only_file_system_as_working_directory(work):
    script = textwrap.dedent("""\
        mount --bind . . && mount -o remount,ro,bind . || exit 99
        cd . && "$PY" -m rover_cosim.cli run --stop-time 0.01
        """)
    p = subprocess.run(["unshare", "-m", "sh", "-c", f'cd "{work}" && {script}'], capture_output=True, text=True,
                       timeout=PATIENCE, env={**os.environ, "PY": sys.executable})
    if p.returncode == 99:
        pytest.skip("a read-only bind mount is not permitted here")
    error_line(p, 1, "cannot create or open the folder build", "Read-only file system")


# -- the C compiler --------------------------------------------------------------------------------


@pytest.mark.parametrize("cc, fragment", [
    ('gcc "unclosed', "$CC is 'gcc \"unclosed', which is not a command line (No closing quotation)"),
    ("no-such-compiler", "$CC is 'no-such-compiler', which is not a command found on PATH"),
    ("/etc/passwd", "which is not a command found on PATH"),
    ("false", "compiling python_loader.c with false failed (exit 1)"),
    ("gcc -fno-such-option", "compiling python_loader.c with gcc -fno-such-option failed (exit 1): "),
], ids=["unclosed quote", "not a command", "not executable", "a compiler that fails", "a bad flag"])
def test_a_malformed_cc_is_one_line(work, cc, fragment):
    if cc.startswith("gcc") and shutil.which("gcc") is None:
        pytest.skip("no gcc here")
    p = cli("build", "--out", work / "fmus", env={**os.environ, "CC": cc})
    line = error_line(p, 1, fragment)
    assert line.count("\n") == 0


def test_a_malformed_cc_when_run_builds_the_default_fmus(work):
    p = cli("run", "--stop-time", "0.01", cwd=work, env={**os.environ, "CC": 'cc "x'})
    error_line(p, 1, "building RoverPlant, IntegralController failed", "$CC is")


# -- HOME, TMPDIR, MPLCONFIGDIR -----------------------------------------------------------------------


def test_no_home(work, fmu_dir):
    env = {k: v for k, v in os.environ.items() if k not in ("HOME", "MPLCONFIGDIR")}
    p = cli("run", *fmu_args(fmu_dir), "--stop-time", "0.1", "--out", work / "r.csv", env=env)
    _no_traceback(p)
    p = cli("plot", work / "r.csv", "--out", work / "figs", env=env)
    _no_traceback(p)
    assert (work / "figs" / "overview-path-I.png").is_file()


@pytest.mark.parametrize("kind", ["missing", "a file", "read-only"])
def test_an_unusable_tmpdir_falls_back_as_python_does(work, fmu_dir, kind):
    """Python's tempfile takes the next usable folder (/tmp, ...) when TMPDIR cannot be used."""
    tmpdir = work / "tmp"
    if kind == "a file":
        tmpdir.write_text("not a folder")
    elif kind == "read-only":
        if not dac_drop_works():
            pytest.skip("as root, needs setpriv to drop CAP_DAC_OVERRIDE")
        tmpdir.mkdir()
        _read_only(tmpdir)
    argv = as_user("run", *fmu_args(fmu_dir), "--stop-time", "0.1", "--out", work / "out" / "r.csv")
    p = run_argv(argv, tmpdir=tmpdir)
    _no_traceback(p)
    assert json.loads((work / "out" / "r.json").read_text())["status"] == "complete"


@needs_mounts
@needs_modes
def test_no_usable_temporary_folder_at_all_is_one_line(fmu_dir):
    """TMPDIR missing, /tmp and /var/tmp read-only, the working directory not writable."""
    here = Path("/dev/shm") if Path("/dev/shm").is_dir() else None
    if here is None:
        pytest.skip("needs /dev/shm for the FMUs while /tmp is hidden")
    import rover_cosim
    hidden = [p for p in (Path(sys.executable).absolute(), Path(rover_cosim.__file__).resolve())
              if p.parts[1:2] in (("tmp",),) or p.parts[1:3] == ("var", "tmp")]
    if hidden:
        pytest.skip(f"the Python under test is under /tmp or /var/tmp ({hidden[0]}), which this test hides")
    place = Path(subprocess.run(["mktemp", "-d", "-p", str(here)], capture_output=True, text=True).stdout.strip())
    try:
        for name in ("RoverPlant.fmu", "IntegralController.fmu"):
            shutil.copy(fmu_dir / name, place)
        (place / "ro").mkdir()
        (place / "ro").chmod(0o555)
        argv = as_user("run", "--plant", place / "RoverPlant.fmu", "--controller", place / "IntegralController.fmu",
                       "--stop-time", "0.1")
        script = textwrap.dedent(f"""\
            mount -t tmpfs -o ro tmpfs /tmp && mount -t tmpfs -o ro tmpfs /var/tmp || exit 99
            cd "{place / 'ro'}" && TMPDIR=/nonexistent {' '.join(f"'{a}'" for a in argv)}
            """)
        p = subprocess.run(["unshare", "-m", "sh", "-c", script], capture_output=True, text=True, timeout=PATIENCE)
        if p.returncode == 99:
            pytest.skip("mounting over /tmp is not permitted here")
        error_line(p, 1, "No usable temporary directory found in", "/nonexistent", "/tmp")
    finally:
        (place / "ro").chmod(0o755)
        shutil.rmtree(place, ignore_errors=True)


@pytest.mark.parametrize("kind", ["a file", "missing parent", "read-only"])
def test_an_unwritable_mplconfigdir_is_one_note(work, fmu_dir, kind):
    p = cli("run", *fmu_args(fmu_dir), "--stop-time", "0.1", "--out", work / "r.csv")
    assert p.returncode == 0, p.stderr
    config = work / "mpl"
    if kind == "a file":
        config.write_text("not a folder")
    elif kind == "missing parent":
        config = work / "file" / "mpl"
        (work / "file").write_text("x")
    else:
        if not dac_drop_works():
            pytest.skip("as root, needs setpriv to drop CAP_DAC_OVERRIDE")
        config.mkdir()
        _read_only(config)
    p = run_argv(as_user("plot", work / "r.csv", "--out", work / "figs"), env={**os.environ, "MPLCONFIGDIR": str(config)})
    _no_traceback(p)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"note: MPLCONFIGDIR {config} is not a writable folder"), p.stderr
    assert (work / "figs" / "overview-path-I.png").is_file()


# -- the C locale, non-ASCII paths -------------------------------------------------------------------


ASCII_ONLY = {"LC_ALL": "C", "LANG": "C", "PYTHONCOERCECLOCALE": "0", "PYTHONUTF8": "0"}


@pytest.mark.parametrize("locale", [{"LC_ALL": "C"}, {"LC_ALL": "POSIX"}, ASCII_ONLY],
                         ids=["C", "POSIX", "C without UTF-8 coercion"])
def test_the_c_locale_with_non_ascii_paths(work, fmu_dir, locale):
    env = {**os.environ, **locale}
    fmus = work / "fmüs"
    shutil.copytree(fmu_dir, fmus)
    out = work / "résultats ü" / "r€.csv"
    p = cli("run", *fmu_args(fmus), "--stop-time", "0.1", "--out", out, env=env)
    _no_traceback(p)
    assert json.loads(out.with_suffix(".json").read_text())["status"] == "complete"
    _no_traceback(cli("plot", out, "--out", work / "plöts", env=env))
    assert (work / "plöts" / "overview-path-I.png").is_file()
    ssp = work / "é" / "x.ssp"
    _no_traceback(cli("export", *fmu_args(fmus), "--trajectory", fmus / "TrajectorySource.fmu", "--stop-time", "0.1",
                      "--format", "ssp", "--out", ssp, env=env))
    _no_traceback(cli("run", "--system", ssp, "--out", work / "é" / "s.csv", env=env))
    _no_traceback(cli("sweep", *fmu_args(fmus), "--stop-time", "0.05", "--grid", "controller.k_p=1,2", "--workers",
                      "1", "--out", work / "swé", env=env))
    p = cli("run", "--plant", fmus / "nöne.fmu", "--controller", fmus / "IntegralController.fmu", env=env)
    # the name as the user typed it (its bytes), never Python's escapes of what the locale could not decode
    error_line(p, 2, f"FMU file {fmus / 'nöne.fmu'} does not exist")
    assert "\\udc" not in p.stderr, p.stderr


def test_the_benchmark_writes_its_unicode_report_under_the_c_locale(work, fmu_dir):
    """BENCHMARK.md holds '≥', '²' and '×': it is written as UTF-8 whatever the locale."""
    shutil.copytree(fmu_dir, work / "build" / "fmus")
    p = cli("benchmark", "--scenario", "nominal", "--controller", "IntegralController", "--path", "I", "--stop-time",
            "0.2", "--workers", "1", "--out", "bé", "--cache", "cé", cwd=work, env={**os.environ, **ASCII_ONLY})
    _no_traceback(p)
    assert "m²/s³" in (work / "bé" / "BENCHMARK.md").read_text(encoding="utf-8")


# -- files that cannot be read ---------------------------------------------------------------------


@needs_modes
@pytest.mark.parametrize("what", ["--plant", "--controller", "--system", "sweep --plant", "plot"])
def test_a_file_that_cannot_be_read_is_one_line(work, fmu_dir, what):
    locked = work / ("locked.ssp" if what == "--system" else "locked.csv" if what == "plot" else "locked.fmu")
    if what == "--system":
        p = cli("export", *fmu_args(fmu_dir), "--trajectory", fmu_dir / "TrajectorySource.fmu", "--stop-time", "0.1",
                "--format", "ssp", "--out", locked)
        assert p.returncode == 0, p.stderr
        argv = ["run", "--system", locked]
        fragment = f"SSP file {locked} cannot be read: Permission denied"
    elif what == "plot":
        p = cli("run", *fmu_args(fmu_dir), "--stop-time", "0.1", "--out", locked)
        assert p.returncode == 0, p.stderr
        argv = ["plot", locked, "--out", work / "figs"]
        fragment = "cannot be read: Permission denied"
    else:
        shutil.copy(fmu_dir / ("IntegralController.fmu" if what == "--controller" else "RoverPlant.fmu"), locked)
        plant, controller = fmu_args(fmu_dir)[1], fmu_args(fmu_dir)[3]
        if what == "--controller":
            controller = locked
        else:
            plant = locked
        if what.startswith("sweep"):
            argv = ["sweep", "--plant", plant, "--controller", controller, "--stop-time", "0.05", "--grid",
                    "controller.k_p=1,2", "--out", work / "sw"]
        else:
            argv = ["run", "--plant", plant, "--controller", controller, "--stop-time", "0.1"]
        fragment = f"FMU file {locked} cannot be read: Permission denied"
    locked.chmod(0)
    p = run_argv(as_user(*argv), cwd=work)
    error_line(p, 2, fragment)
