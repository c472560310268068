"""Every stage can be stopped (issue 17, property 3).

Each test starts the real command line in its own session, waits for a state
it can observe (a process of a stage, a file, a connection accepted, a line
printed), sends SIGINT to the whole process group (as a terminal does) or
SIGTERM to the process, and checks the exit status (130 or 143), one line on
stderr, the time to stop, and that no process of the command is left (found
by an environment mark, tests/processes.py): not its children, pool workers,
Dask workers, a compiler, or what FMU code started.

Stages: building FMUs (a $CC that never returns), connecting to a "Dask
scheduler" that accepts and never answers, a LocalCluster with a case that
never returns, a local pool with such a case, planning a 10^6-case grid,
an in-process report run, the benchmark's sweep, drawing figures.
"""
import os
import pty
import select
import shlex
import shutil
import signal
import socket
import sys
import time
import uuid
from pathlib import Path

import pytest

from hostile_fmus import hostile_controller_fmu  # noqa: F401
from processes import MARK, marked, start, wait_until

#: Most seconds from the signal to the end of the process: the property asks for "a second or two"; this bound
#: is generous, for a machine whose other core is busy.
BOUND = 8.0
SIGNALS = [(signal.SIGINT, "group", 130, "Ctrl-C"), (signal.SIGTERM, "process", 143, "SIGTERM")]
IDS = ["Ctrl-C to the group", "SIGTERM"]


def _env(tmp_path, **extra):
    tmpdir = tmp_path / "tmp"
    tmpdir.mkdir(exist_ok=True)
    mark = uuid.uuid4().hex
    return {**os.environ, "TMPDIR": str(tmpdir), MARK: mark, **extra}, mark


def _stop(proc, signum, target):
    started = time.monotonic()
    if target == "group":
        os.killpg(proc.pid, signum)
    else:
        os.kill(proc.pid, signum)
    try:
        out, err = proc.communicate(timeout=120)
    except Exception:
        os.killpg(proc.pid, signal.SIGKILL)
        raise
    return time.monotonic() - started, out, err


def _check_stopped(proc, took, err, code, name, mark):
    assert proc.returncode == code, f"exit {proc.returncode}: {err[-2000:]}"
    lines = [line for line in err.splitlines() if line.startswith("rover-cosim:")]
    assert len(lines) == 1 and f"interrupted ({name})" in lines[0], err[-2000:]
    assert "Traceback" not in err, err[-2000:]
    assert took < BOUND, f"{took:.1f} s from the signal to the end"
    wait_until(lambda: not marked(mark), "no process of the command left", patience=5)
    return lines[0]


def _need_dask():
    """Skip without Dask (looked up, not imported: this test process stays as it was)."""
    import importlib.util

    if importlib.util.find_spec("distributed") is None:
        pytest.skip("--dask needs Dask: pip install 'rover-cosim[distributed]'")


# -- building FMUs: a compiler that never returns ------------------------------------------------------


@pytest.mark.parametrize("signum, target, code, name", SIGNALS, ids=IDS)
@pytest.mark.parametrize("command", [["build", "--out", "fmus"], ["run", "--stop-time", "0.1"],
                                     ["export", "--format", "osp", "--out", "osp"],
                                     ["sweep", "--grid", "controller.tau=0.1,0.2", "--out", "s", "--no-plots"]],
                         ids=["build", "run", "export", "sweep"])
def test_a_stop_while_the_compiler_runs(tmp_path, command, signum, target, code, name):
    started_file = tmp_path / "cc-started"
    cc = f"sh -c {shlex.quote(f'touch {started_file}; exec sleep 3600')} cc"
    env, mark = _env(tmp_path, CC=cc)
    work = tmp_path / "work"
    work.mkdir()
    proc = start(*command, env=env, cwd=work)    # no build/fmus here: it builds them first
    wait_until(started_file.exists, "the compiler running", proc)
    took, _, err = _stop(proc, signum, target)
    _check_stopped(proc, took, err, code, name, mark)


# -- connecting to Dask ----------------------------------------------------------------------------------


class _SilentServer:
    """A TCP server on localhost that accepts connections and never answers (a port that is not Dask).

    No thread: ``accepted()`` takes the connections waiting, as the test polls it.
    """

    def __init__(self):
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(16)
        self.sock.setblocking(False)
        self.port = self.sock.getsockname()[1]
        self.held = []

    def accepted(self):
        while True:
            try:
                conn, _ = self.sock.accept()
            except BlockingIOError:
                return bool(self.held)
            self.held.append(conn)

    def close(self):
        self.sock.close()
        for conn in self.held:
            conn.close()


@pytest.mark.parametrize("signum, target, code, name", SIGNALS, ids=IDS)
def test_a_stop_while_connecting_to_a_port_that_is_not_dask(tmp_path, plant_fmu, controller_fmu, signum, target,
                                                           code, name):
    _need_dask()
    server = _SilentServer()
    try:
        env, mark = _env(tmp_path)
        proc = start("sweep", "--plant", plant_fmu, "--controller", controller_fmu, "--grid", "controller.tau=0.1,0.2",
                     "--stop-time", "0.1", "--dask", f"tcp://127.0.0.1:{server.port}", "--no-plots",
                     "--out", tmp_path / "s", env=env)
        wait_until(server.accepted, "the connection accepted", proc)
        took, _, err = _stop(proc, signum, target)
        line = _check_stopped(proc, took, err, code, name, mark)
        assert "0 of 2 cases done" in line, line
    finally:
        server.close()


@pytest.mark.parametrize("backend", [["--dask", "local"], []], ids=["dask local", "local pool"])
@pytest.mark.parametrize("signum, target, code, name", SIGNALS, ids=IDS)
def test_a_stop_while_a_case_never_returns(tmp_path, plant_fmu, hostile_controller_fmu, backend, signum, target, code,
                                          name):
    if backend:
        _need_dask()
    hang = tmp_path / "hanging"
    env, mark = _env(tmp_path, HOSTILE_HANG_FILE=str(hang))
    out = tmp_path / "s"
    # fail_time 0.05 hangs at once; 9 finishes (stop time 0.2)
    proc = start("sweep", "--plant", plant_fmu, "--controller", hostile_controller_fmu, "--set", "controller.mode=14",
                 "--grid", "controller.fail_time=9,0.05", "--stop-time", "0.2", "--workers", "2", *backend,
                 "--no-plots", "--out", out, env=env)
    wait_until(hang.exists, "the case that never returns", proc)
    took, _, err = _stop(proc, signum, target)
    _check_stopped(proc, took, err, code, name, mark)
    assert (out / "summary.csv").is_file()


# -- planning --------------------------------------------------------------------------------------------


def _million_grid():
    return ["--grid", "controller.k_p=" + ",".join(f"{0.001 * (i + 1):g}" for i in range(1000)),
            "--grid", "controller.tau=" + ",".join(f"{0.05 + 0.0001 * i:.4f}" for i in range(1000))]


def test_a_million_case_grid_is_refused_at_once_saying_what_it_would_cost(tmp_path, plant_fmu, controller_fmu):
    env, mark = _env(tmp_path)
    started = time.monotonic()
    proc = start("sweep", "--plant", plant_fmu, "--controller", controller_fmu, *_million_grid(), "--stop-time", "0.1",
                 "--out", tmp_path / "s", env=env)
    out, err = proc.communicate(timeout=120)
    took = time.monotonic() - started
    assert proc.returncode == 2, err
    assert err.count("\n") == 1, err
    assert "the sweep has 1000000 cases (1 x 1000 x 1000), more than the limit of 100000" in err
    assert "1000000 files in DIR/cache/" in err and "summary.csv of about" in err and "of memory" in err
    assert "give --max-cases 1000000 to run them anyway" in err
    assert took < 30, f"refused after {took:.1f} s"
    assert not (tmp_path / "s").exists()


def test_a_million_case_grid_starts_at_once_shows_progress_and_stops(tmp_path, plant_fmu, controller_fmu):
    """With --max-cases the first cases run within seconds (planning is lazy); SIGTERM keeps what finished."""
    env, mark = _env(tmp_path)
    out = tmp_path / "s"
    started = time.monotonic()
    proc = start("sweep", "--plant", plant_fmu, "--controller", controller_fmu, *_million_grid(), "--max-cases",
                 "1000000", "--stop-time", "0.05", "--workers", "2", "--no-plots", "--out", out, env=env)
    def entry_written():   # a cache entry in place (not the temporary .NAME.part it is written as)
        return (out / "cache").is_dir() and any(p.suffix == ".json" and not p.name.startswith(".")
                                                for p in (out / "cache").iterdir())

    wait_until(entry_written, "the first case finished", proc)
    first = time.monotonic() - started
    took, _, _ = _stop(proc, signal.SIGTERM, "process")
    assert proc.returncode == 143
    assert first < 60, f"the first case finished {first:.1f} s after the start"
    assert took < BOUND
    rows = (out / "summary.csv").read_text().splitlines()
    assert len(rows) >= 2 and rows[1].startswith('"I",0.001,0.05'), rows[:3]
    wait_until(lambda: not marked(mark), "no process of the sweep left", patience=5)


def test_a_million_case_grid_shows_its_progress_on_a_terminal(tmp_path, plant_fmu, controller_fmu):
    import subprocess

    env, mark = _env(tmp_path)
    master, slave = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "rover_cosim.cli", "sweep", "--plant", str(plant_fmu),
                             "--controller", str(controller_fmu), *_million_grid(), "--max-cases", "1000000",
                             "--stop-time", "0.05", "--workers", "2", "--no-plots", "--out", str(tmp_path / "s")],
                            stdout=subprocess.DEVNULL, stderr=slave, env=env, start_new_session=True)
    os.close(slave)
    seen = b""
    deadline = time.monotonic() + 120
    try:
        while b"/1000000 cases" not in seen and time.monotonic() < deadline and proc.poll() is None:
            if select.select([master], [], [], 0.5)[0]:
                try:
                    seen += os.read(master, 4096)
                except OSError:
                    break
        assert b"1000000 cases (1 x 1000 x 1000) on 2 local workers" in seen, seen[-500:]
        assert b"/1000000 cases" in seen, seen[-500:]
        started = time.monotonic()
        os.kill(proc.pid, signal.SIGTERM)
        while proc.poll() is None and time.monotonic() - started < 60:
            if select.select([master], [], [], 0.2)[0]:
                try:
                    seen += os.read(master, 4096)
                except OSError:
                    pass
        assert proc.returncode == 143 and time.monotonic() - started < BOUND
        assert b"rover-cosim: interrupted (SIGTERM): " in seen
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        os.close(master)
    wait_until(lambda: not marked(mark), "no process of the sweep left", patience=5)


# -- report, benchmark, figures ---------------------------------------------------------------------------


@pytest.mark.parametrize("signum, target, code, name", SIGNALS, ids=IDS)
def test_a_stop_during_an_in_process_report_run(tmp_path, fmu_dir, signum, target, code, name):
    env, mark = _env(tmp_path)
    work = tmp_path / "work"
    shutil.copytree(fmu_dir, work / "build" / "fmus")
    proc = start("report", "--workers", "1", "--path", "II", "--out", tmp_path / "report", env=env, cwd=work)
    tmpdir = Path(env["TMPDIR"])
    wait_until(lambda: any(tmpdir.iterdir()), "an FMU unpacked for the first run", proc)
    took, _, err = _stop(proc, signum, target)
    _check_stopped(proc, took, err, code, name, mark)
    assert not (tmp_path / "report" / "REPRODUCTION.md").exists()


@pytest.mark.parametrize("signum, target, code, name", SIGNALS, ids=IDS)
def test_a_stop_during_the_benchmark(tmp_path, fmu_dir, signum, target, code, name):
    env, mark = _env(tmp_path)
    work = tmp_path / "work"
    shutil.copytree(fmu_dir, work / "build" / "fmus")
    proc = start("benchmark", "--scenario", "nominal,offset", "--path", "II,III", "--workers", "2",
                 "--out", tmp_path / "b", "--cache", tmp_path / "c", env=env, cwd=work)
    wait_until(lambda: (tmp_path / "c" / "cache").is_dir() and any((tmp_path / "c" / "cache").iterdir()),
               "a run finished", proc)
    took, _, err = _stop(proc, signum, target)
    line = _check_stopped(proc, took, err, code, name, mark)
    assert "was not written" in line and not (tmp_path / "b" / "BENCHMARK.md").exists()


@pytest.fixture(scope="module")
def long_results(tmp_path_factory, plant_fmu, controller_fmu):
    """A results CSV of 60 000 rows (path I, every step for 60 s)."""
    import subprocess

    out = tmp_path_factory.mktemp("long") / "r.csv"
    p = subprocess.run([sys.executable, "-m", "rover_cosim.cli", "run", "--plant", str(plant_fmu), "--controller",
                        str(controller_fmu), "--stop-time", "60", "--output-interval", "0.001", "--out", str(out)],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    return out


@pytest.mark.parametrize("signum, target, code, name", SIGNALS, ids=IDS)
def test_a_stop_while_figures_are_drawn(tmp_path, long_results, signum, target, code, name):
    env, mark = _env(tmp_path)
    figures = tmp_path / "figures"
    figures.mkdir()
    proc = start("plot", long_results, "--out", figures, "--dpi", "300", env=env)
    wait_until(lambda: any(figures.iterdir()), "the first figure written", proc)
    took, _, err = _stop(proc, signum, target)
    _check_stopped(proc, took, err, code, name, mark)


# -- a case Dask cancelled -------------------------------------------------------------------------------


def test_a_case_dask_cancelled_is_the_stop_when_one_arrives_else_a_failed_row():
    """Ctrl-C to the group reaches a LocalCluster's workers too: the scheduler cancels their cases, and a
    future can be done *because* it was cancelled before the sweep reads its own signal.  Such a future is
    the stop (the sweep then writes its summary), never an exception out of the backend; cancelled with no
    stop, it is a failed row that is not cached."""
    _need_dask()
    from distributed import Client, LocalCluster

    from rover_cosim.signals import StopSignals
    from rover_cosim.sweep.dask_backend import _taken

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0") as cluster, \
            Client(cluster) as client:
        # a resource no worker has: the case waits and never runs, so nothing is left running to close
        future = client.submit(time.sleep, 60, pure=False, resources={"absent": 1})
        client.cancel([future])
        wait_until(future.cancelled, "the case cancelled", patience=30)
        row = _taken(future, None)
        assert row["status"] == "failed" and row["transient"], row
        assert row["reason"].startswith("the Dask scheduler cancelled the case:"), row
        with StopSignals() as stop:
            os.kill(os.getpid(), signal.SIGINT)   # recorded, not raised (raising=False)
            wait_until(lambda: stop.requested, "the signal recorded", patience=5)
            assert _taken(future, stop) is None
