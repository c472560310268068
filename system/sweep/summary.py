"""What a sweep found: its rows, summary.csv (written and read back), and the best case beside those at round-off.

Figures of a summary are drawn by :mod:`rover_cosim.sweep_plots`.
"""
import csv
import math
from dataclasses import dataclass
from pathlib import Path

from ..results import atomic_file
from .plan import METRICS


@dataclass
class Summary:
    columns: list
    rows: list            # dicts, in grid order
    computed: int         # cases run now
    cached: int           # cases served from the cache
    path: Path = None

    @property
    def failed(self):
        return [r for r in self.rows if r["status"] != "complete"]


def _row(point, outcome):
    row = dict(point.coords)
    metrics = outcome.get("metrics") or {}
    for name in METRICS:
        row[name] = metrics.get(name, float("nan"))
    row["wall_time_s"] = outcome["wall_time_s"]
    row["status"] = "complete" if outcome["status"] == "complete" else "failed"
    row["reason"] = outcome["reason"] or ""
    row["case_id"] = point.case_id
    return row


def write_summary(path, columns, rows, root=None):
    """summary.csv: quoted header, strings quoted, numbers as repr (17 digits, round-trip exact)."""
    path = Path(path)
    with atomic_file(path, "w", root) as f:
        writer = csv.writer(f, quoting=csv.QUOTE_NONNUMERIC, lineterminator="\n")
        writer.writerow(columns)
        for row in rows:
            writer.writerow([row[c] for c in columns])
    return path


def read_summary(path):
    """Read summary.csv back: a list of dicts (numbers as float)."""
    with open(path, newline="") as f:
        reader = csv.reader(f, quoting=csv.QUOTE_NONNUMERIC)
        columns = next(reader)
        return [dict(zip(columns, r)) for r in reader]


def best(rows, metric="max_error_m", floor=None):
    """The complete row with the smallest finite ``metric`` at or above ``floor``, or None.

    ``floor`` (default :data:`rover_cosim.plots.ROUND_OFF_M` for an error in m) leaves out
    rows at round-off: an exact equilibrium of the loop (path I from its reference
    start) ends at ~6e-15 m whatever the parameters, which says nothing about them.
    Count those with :func:`round_off_rows`.
    """
    floor = _round_off_floor(metric) if floor is None else floor
    done = [r for r in _finite_rows(rows, metric) if r[metric] >= floor]
    return min(done, key=lambda r: r[metric]) if done else None


def round_off_rows(rows, metric="max_error_m"):
    """The complete rows whose ``metric`` is below the round-off floor (see :func:`best`)."""
    floor = _round_off_floor(metric)
    return [r for r in _finite_rows(rows, metric) if r[metric] < floor]


def best_lines(rows, grid):
    """What the sweep found, in lines to print: the cases at round-off, counted, and the best of the rest.

    ``grid`` holds the swept parameters (its keys name the best case's coordinates after its path).
    """
    from ..plots import ROUND_OFF_M

    lines = []
    at_round_off = round_off_rows(rows)
    if at_round_off:
        n = len(at_round_off)
        lines.append(f"{n} case{'s' if n != 1 else ''} at round-off (max error below {ROUND_OFF_M:.0e} m: an exact "
                     f"equilibrium of the loop, which says nothing about the parameters; errors.png greys "
                     f"{'them' if n != 1 else 'it'} out)")
    top = best(rows)
    if top is not None:
        coords = ", ".join(f"{k} = {top[k]:g}" if k != "path" else f"path {top[k]}" for k in ["path", *grid])
        rest = " among the rest" if at_round_off else ""
        lines.append(f"smallest max error{rest} {top['max_error_m']:.3e} m at {coords}")
    return lines


def _round_off_floor(metric):
    from ..plots import ROUND_OFF_M

    return ROUND_OFF_M if metric.endswith("_error_m") else -math.inf


def _finite_rows(rows, metric):
    return [r for r in rows if r["status"] == "complete" and math.isfinite(r[metric])]
