"""`rover-cosim run` says when its step is too coarse for the controller's bandwidth (issue 19, section 3).

The integral controller's sampled steering loop is stable while
omega_n h < 2 (sqrt(1 + zeta^2) - zeta) (rover_cosim.mechanisms.steering).
A run at or above it gets one ``note:`` line before it starts; each case here is
a real run, and either side of the bound the measured error shows why.
"""
import math
import re

import pytest

from hostile import cli, fmu_args
from rover_cosim.mechanisms import stable_omega_n_h


def run(fmu_dir, *args, controller="IntegralController"):
    argv = ["run", "--plant", fmu_dir / "RoverPlant.fmu", "--controller", fmu_dir / f"{controller}.fmu", *args]
    p = cli(*argv)
    assert p.returncode == 0, (args, p.stderr)
    return p


def coarse_notes(p):
    return [line for line in p.stderr.splitlines() if line.startswith("note: h = ") and "too coarse" in line]


def max_error(p):
    return float(re.search(r"tracking error\s+max (\S+) m", p.stdout).group(1))


def test_the_issue_s_case_gets_the_coarse_step_note_and_the_saturation_note(fmu_dir):
    """`run --path I --step 0.02`: omega_n h = 100 * 0.02 = 2, above 1.04 at zeta = 0.7."""
    p = run(fmu_dir, "--path", "I", "--step", "0.02", "--stop-time", "4")
    notes = coarse_notes(p)
    assert len(notes) == 1, p.stderr
    for fragment in ("h = 0.02 s", "omega_n h = 2 ", "omega_n = 100 rad/s", "above 1.04,", "zeta = 0.7;",
                     "a step below 0.0104 s"):
        assert fragment in notes[0], (fragment, notes[0])
    saturation = [line for line in p.stderr.splitlines() if "was at its limit" in line]
    assert len(saturation) == 1 and "the controller drove the wheels there itself" in saturation[0], p.stderr
    assert max_error(p) > 0.1, "path I at h = 0.02 s tracks badly"


@pytest.mark.parametrize("step, noted", [("0.01", False), ("0.011", True)], ids=["omega_n h 1.0", "omega_n h 1.1"])
def test_the_note_follows_the_bound_that_the_error_shows(fmu_dir, step, noted):
    """At zeta = 0.7 the bound is 1.041: h = 10 ms tracks path II to 0.1 mm, h = 11 ms loses it."""
    p = run(fmu_dir, "--path", "II", "--step", step, "--stop-time", "2.2")
    assert bool(coarse_notes(p)) == noted, (step, p.stderr)
    error = max_error(p)
    if noted:
        assert error > 0.05, (step, error)
    else:
        assert error < 1e-3, (step, error)


def test_the_bound_uses_the_controller_s_own_zeta(fmu_dir):
    """zeta = 1: the bound is 2 (sqrt 2 - 1) = 0.828, so omega_n h = 0.9 is too coarse, though below 1.04."""
    p = run(fmu_dir, "--path", "II", "--step", "0.009", "--stop-time", "0.9", "--set", "controller.zeta=1")
    notes = coarse_notes(p)
    assert len(notes) == 1 and "omega_n h = 0.9 " in notes[0] and "above 0.828," in notes[0] \
        and "zeta = 1;" in notes[0], p.stderr
    assert math.isclose(stable_omega_n_h(1.0), 2 * (math.sqrt(2) - 1), rel_tol=1e-15)


@pytest.mark.parametrize("args", [
    ("--path", "II", "--step", "0.02", "--stop-time", "1", "--set", "controller.omega_n=40"),   # omega_n h = 0.8
    ("--path", "II", "--stop-time", "1"),                                                        # the default step
], ids=["omega_n 40 at 20 ms", "default step"])
def test_a_step_inside_the_bound_says_nothing(fmu_dir, args):
    p = run(fmu_dir, *args)
    assert coarse_notes(p) == [] and "too coarse" not in p.stderr, (args, p.stderr)


def test_a_controller_without_omega_n_and_zeta_says_nothing(fmu_dir):
    p = run(fmu_dir, "--path", "II", "--step", "0.02", "--stop-time", "1", controller="KanayamaController")
    assert "too coarse" not in p.stderr, p.stderr
