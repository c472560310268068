"""`rover-cosim report` on the sweep's worker pool (sweep.run_tasks): the same bytes as one task after another,
no worker, temporary folder or half-written file left behind, and generic tasks that fail or stop cleanly.
"""
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pytest

from processes import alive, children, start, wait_until
from rover_cosim import report
from rover_cosim.sweep import Task, run_tasks, task_error


def _files(folder):
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _children():
    """This process's live children but multiprocessing's resource tracker: the first pool that spawns its
    workers (it does when this process has other threads) starts the tracker, which lives as long as this
    process, as in any program that uses multiprocessing."""
    from multiprocessing import resource_tracker

    tracker = getattr(resource_tracker._resource_tracker, "_pid", None)
    return {pid for pid in children(os.getpid()) if alive(pid) and pid != tracker}


def _command_line(pid):
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return "(gone)"


@pytest.fixture
def no_worker_left():
    """After the test, no child process of this one that was not there before it (other tests leave some)."""
    before = _children()
    yield
    left = _children() - before
    assert left == set(), {pid: _command_line(pid) for pid in left}


def test_parallel_report_is_byte_identical_to_the_serial_one(plant_fmu, controller_fmu, tmp_path, monkeypatch,
                                                              no_worker_left):
    import matplotlib

    tmpdir = tmp_path / "tmp"
    tmpdir.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmpdir))   # worker and drawing folders go here, and must go
    fmus = {"plant": plant_fmu, "controller": controller_fmu}
    serial = report.run_report(tmp_path / "serial", paths=("I",), fmus=fmus, workers=1)
    # A caller's rcParams reach neither the workers (forked with them) nor this process's figures.
    monkeypatch.setitem(matplotlib.rcParams, "axes.facecolor", "yellow")
    monkeypatch.setitem(matplotlib.rcParams, "font.family", ["serif"])
    lines = []
    parallel = report.run_report(tmp_path / "parallel", paths=("I",), fmus=fmus, workers=2, log=lines.append)
    assert parallel == serial
    a, b = _files(tmp_path / "serial"), _files(tmp_path / "parallel")
    assert sorted(a) == sorted(b) and len(a) == 2 + 8 + 1 + 9   # json and md, (a) 7 + 1, (b) 1, (c) 7 + 1 + 1
    assert [name for name in a if a[name] != b[name]] == []
    assert [line.split()[2] for line in lines] == ["(a)", "(b)", "(c)"]   # logged in the serial order
    assert list(tmpdir.iterdir()) == []


def test_ctrl_c_during_report_exits_130_and_leaves_nothing(fmu_dir, tmp_path):
    """A terminal's Ctrl-C reaches the CLI and its workers; figures are whole or absent, no process outlives it."""
    import uuid

    import psutil

    shutil.copytree(fmu_dir, tmp_path / "build" / "fmus")   # the CLI finds them up to date and builds nothing
    tmpdir = tmp_path / "tmp"
    tmpdir.mkdir()
    mark = uuid.uuid4().hex
    env = {**os.environ, "TMPDIR": str(tmpdir), "ROVER_SWEEP_TEST_MARK": mark}
    out = tmp_path / "rep"
    proc = start("report", "--path", "II", "--out", out, env=env, cwd=tmp_path)
    try:
        # when this process writes the figures of the first case, (c) still runs (for about 3 s more)
        wait_until(lambda: list(out.rglob("*.png")), "the first figures", proc)
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
    assert proc.returncode == 130, err
    assert "Traceback" not in err, err
    assert [line for line in err.splitlines() if line.startswith("rover-cosim:")] == \
        ["rover-cosim: interrupted (Ctrl-C)"], err
    assert list(out.rglob("*.part")) == []
    from PIL import Image

    for png in out.rglob("*.png"):   # whole files only
        with Image.open(png) as image:
            image.load()

    def marked():
        found = []
        for p in psutil.process_iter():
            try:
                if p.environ().get("ROVER_SWEEP_TEST_MARK") == mark:
                    found.append(p.pid)
            except (psutil.AccessDenied, psutil.NoSuchProcess, psutil.ZombieProcess):
                pass
        return found
    wait_until(lambda: not marked(), "no report process left", patience=10)
    assert list(tmpdir.iterdir()) == []


# -- generic tasks on the pool -------------------------------------------------------------------------

def test_task_outcomes_values_errors_and_values_that_do_not_pickle(no_worker_left):
    tasks = [Task(math.sqrt, (4.0,)), Task(math.sqrt, (-1.0,)), Task(threading.Lock), Task(os.getpid), Task(abs, (-3,))]
    out = dict(run_tasks(tasks, workers=2))
    assert sorted(out) == [0, 1, 2, 3, 4]
    assert out[0]["status"] == "complete" and out[0]["value"] == 2.0
    assert out[1]["status"] == "failed" and out[1]["reason"] == "ValueError: math domain error"
    error = task_error(out[1])
    assert type(error) is ValueError and "Traceback" in str(error.__cause__)   # the worker's traceback
    assert out[2]["status"] == "failed" and out[2]["reason"].startswith("its outcome cannot be sent back: TypeError")
    assert out[3]["value"] != os.getpid()          # in another process
    assert out[4]["value"] == 3                    # the worker that could not send a value goes on


def test_a_task_that_hangs_times_out_and_one_that_kills_its_worker_fails_after_a_retry(no_worker_left):
    started = time.monotonic()
    out = dict(run_tasks([Task(time.sleep, (60,)), Task(os._exit, (3,)), Task(abs, (-2,))], workers=2, timeout=0.5))
    assert time.monotonic() - started < 10
    assert out[0]["status"] == "failed" and out[0]["reason"] == "timed out after 0.5 s (the worker was killed)"
    assert out[1]["status"] == "failed" and \
        out[1]["reason"] == "the worker process died running this task (exit code 3), twice"
    assert out[2]["status"] == "complete" and out[2]["value"] == 2


def _mark_then_sleep(folder, name):
    """A task that says it has started (a file in ``folder``), then sleeps for a minute."""
    (Path(folder) / name).touch()
    time.sleep(60)


def test_a_stop_kills_workers_running_tasks_at_once(no_worker_left, tmp_path):
    """A Task cannot end early and its outcome is not wanted: its worker is killed, not given the grace."""
    from rover_cosim.signals import StopSignals
    from rover_cosim.supervise import GRACE

    marks, sent = tmp_path / "started", tmp_path / "sent"
    marks.mkdir()
    with StopSignals() as stop:
        # the signal comes from another process, once both tasks run (their marks are there): a thread here
        # would make the pool spawn instead of fork; the time it was sent is written first
        killer = subprocess.Popen(["sh", "-c", f'while [ "$(ls "{marks}" | wc -l)" -lt 2 ]; do sleep 0.01; done; '
                                               f'date +%s.%N > "{sent}"; kill -INT {os.getpid()}'])
        tasks = [Task(_mark_then_sleep, (str(marks), "a")), Task(_mark_then_sleep, (str(marks), "b"))]
        outcomes = list(run_tasks(tasks, workers=2, stop_signals=stop))
        stopped = time.time()
        killer.wait()
    assert stop.requested and outcomes == []
    took = stopped - float(sent.read_text())
    assert took < GRACE / 2, f"{took:.2f} s from the signal to the end of run_tasks"


def test_workers_must_be_a_positive_integer():
    from rover_cosim.scenario import ConfigError

    for bad in (0, -1, 1.5, "2"):
        with pytest.raises(ConfigError, match="workers"):
            run_tasks([Task(abs, (1,))], workers=bad)
        with pytest.raises(ConfigError, match="workers"):
            report.run_report(Path("unused"), workers=bad)
