"""The README's numbers are the measured ones (from the committed report)."""
import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _cases():
    return json.loads((ROOT / "docs" / "reproduction" / "results.json").read_text())["cases"]


def _readme_results_rows():
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## Results (measured)"):text.index("## Command line")]
    rows = [line for line in section.splitlines() if line.startswith("| path ")]
    return [[c.strip() for c in line.strip("|").split("|")] for line in rows if "`rover-cosim run" in line]


def _number(text):
    return float(re.match(r"[-+0-9.e]+", text).group(0))


def test_results_table_matches_report():
    by = {(c["path"], c["configuration"]): c for c in _cases()}
    rows = _readme_results_rows()
    assert len(rows) == 4
    for case_text, command, err, wheel, sat in rows:
        path = case_text.split()[1].rstrip(",")
        config = "a" if "as printed" in case_text else "c"
        c = by[(path, config)]
        assert command.strip("`") == c["command"], case_text
        assert _number(err) == pytest.approx(c["max_error_m"], rel=0.05), case_text
        assert _number(wheel) == pytest.approx(c["max_wheel_speed_m_s"], rel=1e-4), case_text
        assert _number(sat) == pytest.approx(100 * c["saturated_fraction"], abs=0.05), case_text
