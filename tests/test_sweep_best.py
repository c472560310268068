"""The sweep's "smallest max error" line: round-off cases are counted, not named the best."""
import subprocess
import sys

from rover_cosim.sweep import best, best_lines, round_off_rows


def _row(path, error, status="complete"):
    return {"path": path, "max_error_m": error, "status": status}


def test_round_off_is_counted_and_the_best_is_taken_among_the_rest():
    rows = [_row("I", 6e-15), _row("II", 1.2e-5), _row("III", 1.1e-5), _row("II", 1e-9, "failed"),
            _row("III", float("nan"))]
    assert [r["path"] for r in round_off_rows(rows)] == ["I"]
    assert best(rows)["max_error_m"] == 1.1e-5
    assert best(rows, floor=0.0)["max_error_m"] == 6e-15, "floor=0 gives the plain minimum"
    assert best([_row("I", 6e-15)]) is None, "every case at round-off: no best"



def test_the_lines_count_the_round_off_cases_and_name_the_best_of_the_rest_by_its_coordinates():
    rows = [{**_row("I", 6e-15), "controller.tau": 0.1}, {**_row("II", 1.2e-5), "controller.tau": 0.2},
            {**_row("III", 1.1e-5), "controller.tau": 0.3}]
    assert best_lines(rows, {"controller.tau": [0.1, 0.2, 0.3]}) == [
        "1 case at round-off (max error below 1e-12 m: an exact equilibrium of the loop, which says nothing about "
        "the parameters; errors.png greys it out)",
        "smallest max error among the rest 1.100e-05 m at path III, controller.tau = 0.3"]
    assert best_lines(rows[1:], {}) == ["smallest max error 1.100e-05 m at path III"], "no round-off: no count"
    assert best_lines(rows[:1] * 2, {})[0].startswith("2 cases at round-off") and \
        best_lines(rows[:1] * 2, {})[0].endswith("greys them out)") and len(best_lines(rows[:1] * 2, {})) == 1, \
        "every case at round-off: counted, no best named"

def test_a_real_sweep_over_path_I_from_its_reference_start_says_round_off(tmp_path):
    p = subprocess.run([sys.executable, "-m", "rover_cosim.cli", "sweep", "--path", "I,II", "--stop-time", "0.5",
                        "--workers", "1", "--no-plots", "--out", str(tmp_path / "s")],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()
    assert any(line.startswith("1 case at round-off (max error below 1e-12 m") for line in lines), p.stdout
    top = next(line for line in lines if line.startswith("smallest max error among the rest"))
    assert top.endswith("at path II"), top
