"""The paper's figure set for one run (Figs. 4-10, 11-17, 18-24), drawn from a results file.

Each path has seven figures, in the paper's order::

    1 x-y trajectory, desired and actual      Fig. 4 / 11 / 18
    2 x(t) with x_d(t)                          Fig. 5 / 12 / 19
    3 error z1 = x - x_d                        Fig. 6 / 13 / 20
    4 y(t) with y_d(t)                          Fig. 7 / 14 / 21
    5 error z2 = y - y_d                        Fig. 8 / 15 / 22
    6 theta(t) with theta_des(t)                Fig. 9 / 16 / 23
    7 v_L(t), v_R(t) and the +/- v_max limits  Fig. 10 / 17 / 24

plus a one-page overview with all seven panels.  Plots read a results CSV
(``rover-cosim run --out``) and its JSON sidecar, or an in-memory run; they
never simulate.

Conventions, the same in every figure:

- the error axes are symmetric-log, linear within +/- ``ERROR_LINTHRESH`` m,
  so that 1e-7 m and 4 m errors read on one kind of axis; an error of one sign
  gets that side only;
- maxima quoted in legends are the run's per-step metrics from the sidecar
  (``TrackingMetrics``, every communication step), not maxima of the recorded
  rows; without a sidecar they are the rows' maxima, and say so;
- errors below ``ROUND_OFF_M`` are labelled round-off;
- theta is the plant's continuous (unwrapped) heading; theta_des, which the
  controller computes with atan2 in (-pi, pi], is unwrapped and shifted by a
  whole number of turns to start within pi of theta.  The controller itself
  acts on wrap(theta_des - theta), so the plotted gap, taken modulo 2 pi, is
  what it sees.
"""
import json
import math
import os
import re
from pathlib import Path

import numpy as np

from .archive import show
from .options import DEFAULT_DPI, FIGURE_FORMATS

#: Rover 5 wheel limit from the paper (1 km/h), used only when a results file has no sidecar.
PAPER_V_MAX = 0.27778
#: First figure number of each path's set in the paper.
FIRST_FIGURE = {"I": 4, "II": 11, "III": 18}
#: The seven figures of a set: (key, what it shows).
PANELS = (
    ("xy", "$x$-$y$ trajectory"),
    ("x", "$x(t)$ and $x_d(t)$"),
    ("z1", "error $z_1 = x - x_d$"),
    ("y", "$y(t)$ and $y_d(t)$"),
    ("z2", "error $z_2 = y - y_d$"),
    ("theta", r"heading $\theta(t)$ and $\theta_{des}(t)$"),
    ("wheels", "wheel speeds $v_L(t)$, $v_R(t)$"),
)
FORMATS = FIGURE_FORMATS
#: Symlog error axes are linear within +/- this, m.
ERROR_LINTHRESH = 1e-7
#: Position errors below this are labelled round-off, m.  The paths are 2 m in
#: amplitude, where doubles are spaced 4.4e-16 m apart; a lap of 5e4-1e5 steps
#: on an exact equilibrium (path I, tracking) ends at 6e-15 m.  1e-12 m is over
#: 2000 such spacings.
ROUND_OFF_M = 1e-12
#: Sidecar metric of each error panel (TrackingMetrics, every step).
PEAK_METRIC = {"z1": "max_abs_z1_m", "z2": "max_abs_z2_m", "error": "max_error_m"}
#: What every run has: the time, the trajectory's position and the plant's pose (the contracts'
#: required outputs, rover_cosim.contract).
REQUIRED_COLUMNS = ("time", "x_d", "y_d", "x", "y", "theta")
#: Optional outputs the figures draw when a run has them: the controller's theta_des (Figs. 9, 16,
#: 23), the plant's applied wheel speeds v_L, v_R (Figs. 10, 17, 24; without them the controller's
#: commands v_L_cmd, v_R_cmd are drawn, said so), z1, z2 (else x - x_d, y - y_d).  A figure whose
#: optional columns are missing says so where its curve would be.
OPTIONAL_COLUMNS = ("theta_des", "v_L", "v_R", "v_L_cmd", "v_R_cmd", "z1", "z2")

COLORS = {"desired": "0.15", "actual": "#1f5fbf", "v_L": "#1f5fbf", "v_R": "#c0392b", "limit": "0.45"}
STYLE = {
    "font.size": 9,
    "axes.titlesize": 9,
    "axes.labelsize": 9,
    "legend.fontsize": 8,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
    "axes.grid": True,
    "grid.color": "0.85",
    "grid.linewidth": 0.6,
    "lines.linewidth": 1.3,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "legend.frameon": True,
    "legend.framealpha": 0.9,
    "savefig.bbox": "tight",
    "savefig.pad_inches": 0.12,
    "svg.hashsalt": "rover-cosim",   # stable element ids, so identical runs give identical SVGs
}
SINGLE_SIZE = (6.0, 3.4)      # inches
XY_SIZE = (5.2, 4.6)
OVERVIEW_SIZE = (10.0, 12.0)
ACTUAL_LW = 2.2


def _owners():
    from .contract import OUTPUT, ROLES

    return {p.name: role.name for role in ROLES.values() for p in role.ports if p.causality == OUTPUT}


#: Output name -> the instance (role) that outputs it, for columns recorded as INSTANCE.PORT.
_OWNER = _owners()


class PlotError(ValueError):
    """A results file or option that cannot be plotted (one line: the thing, the value, what is allowed)."""


class Run:
    """Recorded columns of one run plus its sidecar metadata (``{}`` if none)."""

    def __init__(self, columns, data, metadata=None, source=None):
        self.columns = list(columns)
        self.data = np.asarray(data, dtype=float)
        self.metadata = dict(metadata or {})
        self.source = source
        # A port whose name two parts share is recorded as INSTANCE.PORT (rover_cosim.master):
        # each name is looked up as itself, else under the instance whose role outputs it.
        self._index = {c: i for i, c in enumerate(self.columns)}
        for name, inst in _OWNER.items():
            if name not in self._index and f"{inst}.{name}" in self._index:
                self._index[name] = self._index[f"{inst}.{name}"]
        missing = [c for c in REQUIRED_COLUMNS if c not in self._index]
        if missing:
            raise PlotError(f"{source or 'results'}: missing column(s) {', '.join(missing)}; "
                            f"a results file needs {', '.join(REQUIRED_COLUMNS)}")
        if len(self.data) < 2:
            raise PlotError(f"{source or 'results'}: {len(self.data)} data row(s); at least 2 are needed to plot")

    @classmethod
    def from_csv(cls, path):
        """A results CSV and its sidecar, both checked as untrusted files (see :func:`check_values`, :func:`check_sidecar`)."""
        from .results import read_csv, sidecar_path

        path = Path(path)
        if not path.is_file():
            what = "is not a regular file" if path.exists() else "does not exist"   # a FIFO would block
            raise PlotError(f"results file {str(path)!r} {what}")
        try:
            columns, data = read_csv(path)
        except StopIteration:
            raise PlotError(f"results file {str(path)!r} is empty: expected a header row and data") from None
        except ValueError as exc:
            detail = " ".join(str(exc).split())[:200].rstrip(".")
            raise PlotError(f"results file {str(path)!r} is not a rover-cosim results CSV ({detail})") from None
        except OSError as exc:
            raise PlotError(f"results file {str(path)!r} cannot be read: {exc.strerror or exc}") from None
        meta = {}
        side = sidecar_path(path)
        if side.is_file():
            meta = read_sidecar(side)
            from .results import check_pair

            why = check_pair(path, meta)   # a pair left half-replaced, or a CSV changed since
            if why is not None:
                raise PlotError(f"sidecar {str(side)!r} does not describe {str(path)!r}: {why}; move it away to "
                                f"plot without it")
        run = cls(columns, data, meta, source=str(path))
        check_values(run)
        return run

    @classmethod
    def from_result(cls, result, metadata):
        return cls(result.columns, result.data, metadata, source="run")

    def __getitem__(self, name):
        return self.data[:, self._index[name]]

    def has(self, *names):
        """True when the run recorded every one of ``names``."""
        return all(n in self._index for n in names)

    @property
    def path(self):
        return self.metadata.get("path")

    @property
    def row_stride(self):
        """Communication steps between recorded rows, from the sidecar (None without one)."""
        step, interval = self.metadata.get("step"), self.metadata.get("output_interval")
        if not step or not interval:
            return None
        return max(1, round(interval / step))

    def sampling(self):
        """How the rows sample the run, for a label: 'every step', 'rows every 27 steps' or 'recorded rows'."""
        stride = self.row_stride
        if stride == 1:
            return "every step"
        return f"rows every {stride} steps" if stride else "recorded rows"

    def peak(self, key, values):
        """(max |values|, over what) for a label: the per-step metric if the sidecar has it, else the rows'."""
        metrics = self.metadata.get("metrics") or {}
        metric = PEAK_METRIC.get(key)
        if metric in metrics and metrics[metric] is not None and math.isfinite(metrics[metric]):
            return float(metrics[metric]), "every step"
        return float(np.max(np.abs(values))), self.sampling()

    @property
    def v_max(self):
        try:
            return float(self.metadata["parameters"]["plant"]["v_max"])
        except (KeyError, TypeError, ValueError):
            return None


#: Largest sidecar read, bytes (ours are a few kB plus the failure reason).
MAX_SIDECAR = 16 << 20
#: Plotted values must lie within +/- this (m, rad, m/s): 1000 km, or a million radians, is no run
#: of a rover, and beyond ~1.6e6 the 1e-9 floor of a flat signal's axis range is below one ulp
#: (matplotlib then warns of identical limits).  Time within +/- MAX_TIME s.
MAX_VALUE = 1e6
MAX_TIME = 1e9
#: Guidance names as a sidecar may give them (they go into figure titles, which matplotlib parses).
_GUIDANCE_NAME = re.compile(r"[a-z][a-z0-9_-]{0,31}")


def _real(value):
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def read_sidecar(side):
    """The sidecar ``side`` as a dict, checked: every value plotting uses has its type and range.

    A sidecar is data from a file: a JSON object of at most MAX_SIDECAR bytes
    whose ``path`` (used in figure file names) is one of the paper's paths,
    ``guidance`` a plain name, ``time_scale`` and ``step`` finite numbers > 0,
    ``parameters.plant.v_max`` a finite number > 0, ``parameters.controller.law``
    0 or 1, and ``metrics`` numbers.  Anything else is a :class:`PlotError` naming
    the key, the value and what is allowed (move the sidecar away to plot without it).
    """
    where = f"sidecar {str(side)!r}"
    hint = "; move it away to plot without it"
    try:
        with open(side, "rb") as f:
            text = f.read(MAX_SIDECAR + 1)
    except OSError as exc:
        raise PlotError(f"{where} cannot be read: {exc.strerror or exc}") from None
    if len(text) > MAX_SIDECAR:
        raise PlotError(f"{where} is larger than {MAX_SIDECAR >> 20} MiB; a sidecar is a few kB{hint}")
    try:
        meta = json.loads(text)
    except RecursionError:
        raise PlotError(f"{where} is not valid JSON (nested too deep){hint}") from None
    except ValueError as exc:
        raise PlotError(f"{where} is not valid JSON ({' '.join(str(exc).split())[:120]}){hint}") from None
    if not isinstance(meta, dict):
        raise PlotError(f"{where} holds a JSON {type(meta).__name__}, not an object{hint}")

    def bad(key, value, allowed):
        return PlotError(f"{where}: {key} = {show(value)} is not allowed: must be {allowed}{hint}")

    def positive(key, value):
        if not (_real(value) and math.isfinite(value) and value > 0):
            raise bad(key, value, "a finite number > 0")

    path = meta.get("path")
    if path is not None and not (isinstance(path, str) and path in FIRST_FIGURE):
        raise bad("path", path, f"one of {', '.join(FIRST_FIGURE)}")
    guidance = meta.get("guidance")
    if guidance is not None and not (isinstance(guidance, str) and _GUIDANCE_NAME.fullmatch(guidance)):
        raise bad("guidance", guidance, "a name such as 'tracking' or 'paper'")
    for key in ("time_scale", "step"):
        if meta.get(key) is not None:
            positive(key, meta[key])
    parameters = meta.get("parameters")
    if parameters is not None:
        if not isinstance(parameters, dict):
            raise bad("parameters", parameters, "an object")
        for inst in ("plant", "controller"):
            if parameters.get(inst) is not None and not isinstance(parameters[inst], dict):
                raise bad(f"parameters.{inst}", parameters[inst], "an object")
        plant = parameters.get("plant") or {}
        if plant.get("v_max") is not None:
            positive("parameters.plant.v_max", plant["v_max"])
        law = (parameters.get("controller") or {}).get("law")
        if law is not None and not (_real(law) and law in (0, 1)):
            raise bad("parameters.controller.law", law, "0 (corrected) or 1 (as printed)")
    metrics = meta.get("metrics")
    if metrics is not None:
        if not isinstance(metrics, dict):
            raise bad("metrics", metrics, "an object")
        if metrics:
            for key in ("max_error_m", "rms_error_m", "max_wheel_speed_m_s", "v_max_m_s", "saturated_fraction"):
                if not _real(metrics.get(key)):
                    raise bad(f"metrics.{key}", metrics.get(key), "a number")
    return meta


def check_values(run):
    """Refuse a run whose plotted columns hold non-finite or absurd values, or whose time does not increase.

    rover-cosim never writes such a file (a run stops at the step that would
    record a non-finite value); the figures' axis ranges need finite data.
    """
    source = run.source or "results"
    columns = [c for c in (*REQUIRED_COLUMNS, *OPTIONAL_COLUMNS) if run.has(c)]
    t = run["time"]
    for name in columns:
        values = run[name]
        limit = MAX_TIME if name == "time" else MAX_VALUE
        with np.errstate(invalid="ignore"):
            bad = ~np.isfinite(values) | (np.abs(values) > limit)
        if bad.any():
            row = int(np.argmax(bad))
            at = f"t = {t[row]:.9g} s, " if name != "time" and math.isfinite(t[row]) else ""
            raise PlotError(f"{source}: column {name} holds {float(values[row])!r} ({at}data row {row + 1}); plotted values "
                            f"must be finite and within ±{limit:g}")
    steps = np.diff(t)
    if (steps <= 0).any():
        row = int(np.argmax(steps <= 0)) + 1
        raise PlotError(f"{source}: time does not increase at data row {row + 1} ({float(t[row - 1])!r} then "
                        f"{float(t[row])!r}); "
                        f"a results file's time increases strictly")


def figure_stems(path=None):
    """File stems of the seven figures, e.g. ``fig04-path-I-xy``; without a path, ``xy`` etc."""
    if path is None:
        return [key for key, _ in PANELS]
    first = FIRST_FIGURE[path]
    return [f"fig{first + i:02d}-path-{path}-{key}" for i, (key, _) in enumerate(PANELS)]


def overview_stem(path=None):
    return f"overview-path-{path}" if path else "overview"


def describe(meta):
    """One line naming the configuration of a run, from its sidecar ('' if unknown)."""
    if not meta:
        return ""
    parts = []
    if "guidance" in meta:
        parts.append(f"guidance {meta['guidance']}")
    law = (meta.get("parameters") or {}).get("controller", {}).get("law")
    if law is not None:
        parts.append("printed law z4 + z5" if int(law) == 1 else "corrected law")
    if "time_scale" in meta:
        parts.append(f"s = {meta['time_scale']:g}")
    if "step" in meta:
        parts.append(f"h = {1e3 * meta['step']:g} ms")
    return ", ".join(parts)


def _unwrapped_theta_des(run):
    """theta_des unwrapped, shifted by whole turns so it starts within pi of theta."""
    des = np.unwrap(run["theta_des"])
    turns = np.round((run["theta"][0] - des[0]) / (2 * np.pi))
    return des + 2 * np.pi * turns


def _fmt_m(value):
    return f"{value:.3g} m" if value >= 1e-2 else f"{value:.2e} m"


# -- panels: each draws one figure's content on an Axes -------------------------------------------

def draw_xy(ax, run, compact=False):
    # The robot is drawn wide and light, the desired path thin and dashed on top, so that
    # both stay visible when they coincide.
    travel = float(np.sum(np.hypot(np.diff(run["x"]), np.diff(run["y"]))))
    ax.plot(run["x"], run["y"], color=COLORS["actual"], lw=ACTUAL_LW, alpha=0.75,
            label=f"robot $(x, y)$, travels {_fmt_m(travel)}")
    ax.plot(run["x_d"], run["y_d"], "--", color=COLORS["desired"], lw=1.0, label="desired $(x_d, y_d)$")
    ax.plot(run["x_d"][0], run["y_d"][0], "o", ms=6, mfc="none", color=COLORS["desired"], label="start, t = 0")
    ax.plot(run["x"][-1], run["y"][-1], "s", ms=4, color=COLORS["actual"], label=f"robot at t = {run['time'][-1]:.4g} s")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    # below the axes: inside, any corner may hide part of a path
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.11), ncol=2, fontsize=7 if compact else 8)


def _headroom_legend(ax, *series):
    """One-row legend at the top, above the data (the y range is extended to make room)."""
    lo = min(float(np.min(v)) for v in series)
    hi = max(float(np.max(v)) for v in series)
    span = max(hi - lo, 1e-9)
    ax.set_ylim(lo - 0.06 * span, hi + 0.3 * span)
    ax.legend(loc="upper center", ncol=2)


def _draw_signal(ax, run, name, desired, symbol):
    t = run["time"]
    ax.plot(t, run[name], color=COLORS["actual"], lw=ACTUAL_LW, alpha=0.75, label=f"robot ${symbol}(t)$")
    ax.plot(t, run[desired], "--", color=COLORS["desired"], lw=1.0, label=f"desired ${symbol}_d(t)$")
    ax.set_xlabel("t (s)")
    ax.set_ylabel(f"${symbol}$ (m)")
    ax.set_xlim(t[0], t[-1])
    _headroom_legend(ax, run[name], run[desired])


def draw_x(ax, run, compact=False):
    _draw_signal(ax, run, "x", "x_d", "x")


def draw_y(ax, run, compact=False):
    _draw_signal(ax, run, "y", "y_d", "y")


def _error_limits(z, peak):
    """Symlog limits and labelled ticks of an error axis: the decade above the peak, one side if z has one sign.

    The top is the decade above ``peak`` (at least 10 linthresh).  When the drawn
    values stay on one side of the linear band (nothing beyond it on the other
    side), the axis shows that side and the band only.
    """
    top = 10.0 ** math.ceil(math.log10(max(peak, 10 * ERROR_LINTHRESH)) - 1e-12)
    decades = int(round(math.log10(top / ERROR_LINTHRESH)))
    # a labelled tick every decade up to 4 decades, else every other one, counted down
    # from the top; +/- linthresh itself is left unlabelled (it would collide with 0)
    stride = 1 if decades <= 4 else 2
    ticks = sorted(ERROR_LINTHRESH * 10.0 ** k for k in range(decades, 0, -stride))
    lo, hi = float(np.min(z)), float(np.max(z))
    beyond_band = peak >= ERROR_LINTHRESH
    if beyond_band and lo >= -ERROR_LINTHRESH:
        return (-ERROR_LINTHRESH, top), [0.0] + ticks, "positive"
    if beyond_band and hi <= ERROR_LINTHRESH:
        return (-top, ERROR_LINTHRESH), [-v for v in reversed(ticks)] + [0.0], "negative"
    return (-top, top), [-v for v in reversed(ticks)] + [0.0] + ticks, None


def _draw_error(ax, run, name, actual, desired, symbol, compact=False):
    from matplotlib.ticker import SymmetricalLogLocator, NullFormatter

    t = run["time"]
    z = run[name] if run.has(name) else run[actual] - run[desired]
    peak, over = run.peak(name, z)
    drawn = run.sampling()
    (bottom, top), ticks, side = _error_limits(z, peak)
    label = (f"${symbol} = {actual} - {actual}_d$ ({drawn}): max $|{symbol}|$ = {_fmt_m(peak)}"
             + ("" if over == drawn else f" over {over}"))
    if side:
        label += f"\n${symbol}$ {'≥' if side == 'positive' else '≤'} 0 throughout: the {side} side of the axis only"
    ax.plot(t, z, color=COLORS["actual"], label=label)
    ax.set_yscale("symlog", linthresh=ERROR_LINTHRESH, linscale=0.6)
    ax.set_ylim(bottom, top)
    ax.set_yticks(ticks)
    ax.yaxis.set_minor_locator(SymmetricalLogLocator(linthresh=ERROR_LINTHRESH, base=10, subs=[1.0]))
    ax.yaxis.set_minor_formatter(NullFormatter())
    ax.axhspan(-ERROR_LINTHRESH, ERROR_LINTHRESH, color="0.92", zorder=0, lw=0)
    ax.set_xlabel("t (s)")
    ax.set_ylabel(f"${symbol}$ (m)\nsymlog, linear within ±{ERROR_LINTHRESH:.0e} (shaded)")
    ax.set_xlim(t[0], t[-1])
    note = None
    if peak < ROUND_OFF_M:
        scale = float(np.max(np.abs(run[desired])))
        if scale > 0:
            spacing = float(np.spacing(scale))
            ulps = f"; {peak / spacing:.0f} × {spacing:.1e} m, the spacing of doubles at {scale:.3g} m"
        else:
            ulps = ""
        note = (f"max $|{symbol}|$ = {_fmt_m(peak)} over {over}:\nround-off (below {ROUND_OFF_M:.0e} m{ulps}).\n"
                f"At this scale the curve lies on 0.")
    elif peak < 0.05 * ERROR_LINTHRESH:
        note = f"max $|{symbol}|$ = {_fmt_m(peak)} over {over}:\ninside the linear band, the curve lies on 0"
    if note:
        ax.text(0.5, 0.95, note, transform=ax.transAxes, ha="center", va="top", fontsize=7 if compact else 8,
                bbox=dict(boxstyle="round,pad=0.3", fc="white", ec="0.7", alpha=0.95), zorder=5)
    # below the axes: an error curve can fill the whole plot
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.2 if compact else -0.17))


def draw_z1(ax, run, compact=False):
    _draw_error(ax, run, "z1", "x", "x_d", "z_1", compact)


def draw_z2(ax, run, compact=False):
    _draw_error(ax, run, "z2", "y", "y_d", "z_2", compact)


def _missing_note(ax, text, compact=False):
    """Say, in the place of a curve, which optional column a run did not record."""
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", fontsize=7 if compact else 8,
            color="0.25", bbox=dict(boxstyle="round,pad=0.4", fc="white", ec="0.7", alpha=0.95), zorder=5)


#: What a figure says in place of an optional column the run did not record.
NO_THETA_DES = ("$\\theta_{des}$ not recorded: the controller has no output theta_des\n"
                "(a diagnostic, optional in the controller contract)")
NO_WHEELS = ("wheel speeds not recorded: the plant has no outputs v_L, v_R and the\n"
             "controller no v_L_cmd, v_R_cmd")


def draw_theta(ax, run, compact=False):
    t = run["time"]
    ax.plot(t, run["theta"], color=COLORS["actual"], lw=ACTUAL_LW, alpha=0.75, label=r"robot $\theta(t)$ (continuous)")
    ax.set_xlabel("t (s)")
    ax.set_ylabel(r"$\theta$ (rad)")
    ax.set_xlim(t[0], t[-1])
    if not run.has("theta_des"):
        _headroom_legend(ax, run["theta"])
        _missing_note(ax, NO_THETA_DES, compact)
        return
    des = _unwrapped_theta_des(run)
    ax.plot(t, des, "--", color=COLORS["desired"], lw=1.0,
            label=r"$\theta_{des}(t)$ (atan2, unwrapped)")
    _headroom_legend(ax, run["theta"], des)


def draw_wheels(ax, run, compact=False, v_max=None):
    t = run["time"]
    ax.set_xlabel("t (s)")
    ax.set_ylabel("wheel speed (m/s)")
    ax.set_xlim(t[0], t[-1])
    if run.has("v_L", "v_R"):
        ax.plot(t, run["v_L"], color=COLORS["v_L"], label="left $v_L(t)$")
        ax.plot(t, run["v_R"], color=COLORS["v_R"], lw=1.0, label="right $v_R(t)$")
    elif run.has("v_L_cmd", "v_R_cmd"):
        ax.plot(t, run["v_L_cmd"], color=COLORS["v_L"], label="left $v_{L,cmd}(t)$")
        ax.plot(t, run["v_R_cmd"], color=COLORS["v_R"], lw=1.0, label="right $v_{R,cmd}(t)$")
    else:
        _missing_note(ax, NO_WHEELS, compact)
        if v_max is None:
            return
    if v_max is not None:
        for sign in (1, -1):
            ax.axhline(sign * v_max, color=COLORS["limit"], ls=":", lw=1.2, zorder=3,
                       label=f"limit ±{v_max:g} m/s" if sign == 1 else None)
        ax.set_ylim(-1.6 * v_max, 1.6 * v_max)  # room for the legend above the limit
    ax.legend(loc="upper center", ncol=3)


def panel_title(key, what, run):
    """A figure's title: PANELS' text, or what it shows instead where an optional column is missing."""
    if key == "theta" and not run.has("theta_des"):
        return r"heading $\theta(t)$ ($\theta_{des}$ not recorded)"
    if key == "wheels" and not run.has("v_L", "v_R"):
        return ("wheel commands $v_{L,cmd}$, $v_{R,cmd}$ (the plant records no $v_L$, $v_R$)"
                if run.has("v_L_cmd", "v_R_cmd") else "wheel speeds (not recorded)")
    return what


DRAW = {"xy": draw_xy, "x": draw_x, "z1": draw_z1, "y": draw_y, "z2": draw_z2,
        "theta": draw_theta, "wheels": draw_wheels}


def _title(path, number, what, meta):
    head = f"Fig. {number}: path {path}, {what}" if number else (f"path {path}, {what}" if path else what)
    config = describe(meta)
    return f"{head}\n{config}" if config else head


def _style():
    """matplotlib's own defaults with STYLE on top, whatever this process's rcParams say.

    A figure then does not depend on the process that draws it (``rover-cosim
    report`` draws in worker processes, which may be spawned afresh) nor on a
    matplotlibrc or a caller's changes to ``matplotlib.rcParams``.
    """
    import matplotlib.pyplot as plt

    return plt.style.context(["default", STYLE])


def _save(fig, out, fmt, dpi, root=None):
    """Write a figure atomically; no timestamps, so that the same run gives the same file.

    PNGs are reduced to a 256-colour palette (line art loses nothing visible, and
    the files shrink about threefold, which matters for figures kept in git).
    The file appears whole or not at all, and never through a link
    (rover_cosim.outputs.atomic_file: a temporary file beside it, created
    exclusively, renamed, and removed if anything, Ctrl-C too, stops the writing;
    ``root``: the output folder the user named, when ``out`` is below it).
    matplotlib is given the open file, never a path.
    """
    from .outputs import atomic_file

    if fmt != "png":
        metadata = {"svg": {"Date": None}, "pdf": {"CreationDate": None}}[fmt]
        with atomic_file(out, "wb", root) as f:
            fig.savefig(f, format=fmt, dpi=dpi, metadata=metadata)
        return
    import io
    from PIL import Image

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    buffer.seek(0)
    with Image.open(buffer) as image:
        palette = image.convert("RGB").quantize(colors=256, method=Image.Quantize.MEDIANCUT,
                                                dither=Image.Dither.NONE)
    with atomic_file(out, "wb", root) as f:
        palette.save(f, format="png", optimize=True)


#: How far (m) a recorded desired position may be from a path's curve and still be on it.
ON_PATH_TOLERANCE = 5e-3


def _distance_to_path(xd, yd, name, samples=20000):
    """Largest distance (m) of the points (xd, yd) from path ``name``'s curve, and where."""
    from rover_models.trajectories import PATHS

    (ax, wx, px), (ay, wy, py), period = PATHS[name]
    tau = np.linspace(0.0, period, samples, endpoint=False)
    curve = np.column_stack((ax * np.sin(wx * tau + px), ay * np.sin(wy * tau + py)))
    points = np.column_stack((xd, yd))
    worst, at = 0.0, 0
    for start in range(0, len(points), 256):   # in blocks: points x samples distances
        block = points[start:start + 256]
        d = np.sqrt(((block[:, None, :] - curve[None, :, :]) ** 2).sum(axis=2)).min(axis=1)
        i = int(np.argmax(d))
        if d[i] > worst:
            worst, at = float(d[i]), start + i
    return worst, at


def check_path(run, name):
    """Refuse ``--path name`` for rows whose desired positions are not on that path (the time scale need not be known)."""
    from rover_models.trajectories import PATHS

    if not run.has("x_d", "y_d"):
        raise PlotError(f"--path {name}: {run.source or 'the results'} have no x_d, y_d columns to check it "
                        f"against; rover-cosim plot draws results of rover-cosim run")
    xd, yd = run["x_d"], run["y_d"]
    worst, at = _distance_to_path(xd, yd, name)
    if worst > ON_PATH_TOLERANCE:
        fits = [other for other in PATHS if other != name and _distance_to_path(xd, yd, other)[0] <= ON_PATH_TOLERANCE]
        hint = f"; they lie on path {fits[0]}: give --path {fits[0]}" if fits else ""
        raise PlotError(f"--path {name}: the rows' desired positions are not on path {name} ({worst:.3g} m from it "
                        f"at t = {run['time'][at]:.6g} s){hint}")


def plot_run(run, out_dir, fmt="png", path=None, dpi=DEFAULT_DPI, overview=True, figures=True):
    """Draw the figure set (and the overview page) of ``run`` into ``out_dir``.

    Parameters
    ----------
    run : Run
    out_dir : path-like
    fmt : {"png", "svg", "pdf"}
    path : {"I", "II", "III"} or None
        Names the figures with the paper's numbers.  Taken from the sidecar when
        there is one (a different ``path`` is an error); with neither, the files
        carry no figure numbers.
    dpi : int
        Raster resolution (PNG).

    Returns
    -------
    list of Path : the files written, in the paper's order, the overview last.
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if fmt not in FORMATS:
        raise PlotError(f"format {fmt!r} is unknown: must be one of {', '.join(FORMATS)}")
    if not (isinstance(dpi, int) and 20 <= dpi <= 600):
        raise PlotError(f"dpi {dpi!r} is out of range: must be a whole number in 20..600")
    side_path = run.path
    if path is not None and path not in FIRST_FIGURE:
        raise PlotError(f"path {path!r} is unknown: must be one of {', '.join(FIRST_FIGURE)}")
    if side_path is not None and side_path not in FIRST_FIGURE:
        raise PlotError(f"sidecar path {side_path!r} is unknown: must be one of {', '.join(FIRST_FIGURE)}")
    if path is not None and side_path is not None and path != side_path:
        raise PlotError(f"--path {path} contradicts the sidecar, which says path {side_path}")
    if path is not None and side_path is None:
        check_path(run, path)
    path = path or side_path
    v_max = run.v_max if run.v_max is not None else PAPER_V_MAX

    out_dir = Path(out_dir)
    from .outputs import make_folders

    os.close(make_folders(out_dir))   # with its missing parents, each made and opened without following links
    written = []
    with _style():
        if figures:
            first = FIRST_FIGURE.get(path)
            for i, ((key, what), stem) in enumerate(zip(PANELS, figure_stems(path))):
                fig, ax = plt.subplots(figsize=XY_SIZE if key == "xy" else SINGLE_SIZE)
                if key == "wheels":
                    draw_wheels(ax, run, v_max=v_max)
                else:
                    DRAW[key](ax, run)
                ax.set_title(_title(path, first + i if first else None, panel_title(key, what, run), run.metadata))
                out = out_dir / f"{stem}.{fmt}"
                _save(fig, out, fmt, dpi)
                plt.close(fig)
                written.append(out)
        if overview:
            written.append(plot_overview(run, out_dir / f"{overview_stem(path)}.{fmt}", fmt, path, v_max, dpi))
    return written


def plot_overview(run, out, fmt, path, v_max, dpi):
    """All seven panels of a run on one page, with its metrics in the heading."""
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=OVERVIEW_SIZE, layout="constrained")
    grid = fig.add_gridspec(4, 2)
    axes = {
        "xy": fig.add_subplot(grid[0:2, 0]),
        "x": fig.add_subplot(grid[0, 1]),
        "y": fig.add_subplot(grid[1, 1]),
        "z1": fig.add_subplot(grid[2, 0]),
        "z2": fig.add_subplot(grid[2, 1]),
        "theta": fig.add_subplot(grid[3, 0]),
        "wheels": fig.add_subplot(grid[3, 1]),
    }
    first = FIRST_FIGURE.get(path)
    for i, (key, what) in enumerate(PANELS):
        ax = axes[key]
        if key == "wheels":
            draw_wheels(ax, run, compact=True, v_max=v_max)
        else:
            DRAW[key](ax, run, compact=True)
        what = panel_title(key, what, run)
        ax.set_title(f"Fig. {first + i}: {what}" if first else what)
    head = f"Path {path}" if path else "Run"
    config = describe(run.metadata)
    lines = [f"{head}: overview" + (f" ({config})" if config else "")]
    m = run.metadata.get("metrics")
    if m:
        wheels = m.get("wheel_speeds", "plant")
        what = {"plant": "max |wheel|", "commands": "max |command|"}.get(wheels)
        lines.append(f"max |p - p_d| = {_fmt_m(m['max_error_m'])}, RMS {_fmt_m(m['rms_error_m'])};  "
                     + (f"{what} = {m['max_wheel_speed_m_s']:.5f} m/s (limit {m['v_max_m_s']:g} m/s), "
                        f"{'saturated' if wheels == 'plant' else 'at the limit'} "
                        f"{100 * m['saturated_fraction']:.1f} % of steps" if what else "wheel speeds not measured"))
    fig.suptitle("\n".join(lines), fontsize=10)
    _save(fig, out, fmt, dpi)
    plt.close(fig)
    return out


#: Decades below the top that the reference-comparison axis shows.
DECADES_SHOWN = 5
#: Decades above the data kept free for the legend.
LEGEND_DECADES = 2
REFERENCE_SIZE = (6.0, 5.2)


def plot_reference(run, reference, out, fmt="png", dpi=DEFAULT_DPI, floor=1e-17):
    """Co-simulation against the continuous-time loop, log axes, two panels.

    Above: the tracking error of the co-simulation and of the continuous-time
    loop; below: the distance between the two robots (on paths II and III it
    nearly equals the co-simulation's error, so one panel would hide one curve
    under the other).  ``reference`` is the dict of
    :func:`rover_cosim.reference.simulate_reference`, sampled at ``run["time"]``,
    so the continuous loop and the distance are known at the recorded rows only;
    the co-simulation's maximum is the per-step metric when the sidecar has it.
    Both panels show DECADES_SHOWN decades (not below ``floor``); smaller values,
    such as the exact zero at t = 0, are drawn at the bottom edge.
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = run["time"]
    cosim = np.hypot(run["x"] - run["x_d"], run["y"] - run["y_d"])
    cont = np.hypot(reference["x"] - run["x_d"], reference["y"] - run["y_d"])
    gap = np.hypot(run["x"] - reference["x"], run["y"] - reference["y"])
    drawn = run.sampling()
    peak, over = run.peak("error", cosim)
    h = run.metadata.get("step")
    cosim_label = ("co-simulation $|p - p_d|$" + (f", h = {1e3 * h:g} ms" if h else "")
                   + f": max {_fmt_m(peak)} over {over}"
                   + ("" if over == drawn else f" ({_fmt_m(float(cosim.max()))} at the rows drawn)"))
    at_rows = "" if drawn == "every step" else f" ({drawn})"
    panels = (
        ((cosim, dict(color=COLORS["actual"], lw=ACTUAL_LW, alpha=0.75), cosim_label),
         (cont, dict(color=COLORS["desired"], ls="--", lw=1.0),
          f"continuous-time loop $|p_{{ref}} - p_d|$: max {_fmt_m(float(cont.max()))} at the rows{at_rows}")),
        ((gap, dict(color=COLORS["v_R"], lw=1.0),
          f"distance $|p - p_{{ref}}|$: max {_fmt_m(float(gap.max()))} at the rows{at_rows}"),),
    )
    top = max(peak, float(cont.max()), float(gap.max()), 10 * floor)
    top = 10.0 ** math.ceil(math.log10(top) - 1e-12)
    bottom = max(floor, top * 10.0 ** -DECADES_SHOWN)   # lower values are drawn at the bottom edge
    round_off = f": all below {ROUND_OFF_M:.0e} m, round-off" if top <= ROUND_OFF_M else ""
    titles = (f"tracking error of each loop{round_off}", f"distance between the two robots{round_off}")
    with _style():
        fig, axes = plt.subplots(2, 1, figsize=REFERENCE_SIZE, sharex=True, layout="constrained")
        for ax, series, ylabel, title in zip(axes, panels, ("tracking error (m)", "distance (m)"), titles):
            for values, style, label in series:
                ax.plot(t, np.maximum(values, bottom), label=label, **style)
            ax.set_yscale("log")
            # two decades of headroom above the data for the legend
            ax.set_ylim(bottom, top * 10.0 ** LEGEND_DECADES)
            ax.set_yticks([10.0 ** k for k in range(round(math.log10(bottom)), round(math.log10(top)) + 1)])
            ax.set_xlim(t[0], t[-1])
            ax.set_ylabel(f"{ylabel}, log scale")
            ax.set_title(title, fontsize=8.5)
            ax.legend(loc="upper center", ncol=1, fontsize=7.5)
        axes[1].set_xlabel("t (s)")
        fig.suptitle(_title(run.path, None, "co-simulation against the continuous-time loop", run.metadata),
                     fontsize=9)
        _save(fig, out, fmt, dpi)
        plt.close(fig)
    return Path(out)


#: Said when a run has no sidecar and no path is given (the figures cannot be numbered).
NO_SIDECAR = ("note: no sidecar and no --path: figures are named without figure numbers, and the wheel limit drawn is "
              "the paper's 0.27778 m/s")


def plot_file(results, out_dir, fmt="png", path=None, dpi=DEFAULT_DPI, log=None):
    """Draw the figures of the results file ``results`` into ``out_dir``, as ``rover-cosim plot`` does.

    In this order: ``out_dir`` is checked (made only when the figures are
    written); the results are read (:meth:`Run.from_csv`, with the sidecar
    beside them); without a sidecar and a ``path``, :data:`NO_SIDECAR` goes to
    ``log``; then the figures are drawn (:func:`plot_run`).

    Parameters
    ----------
    results : path
        A CSV written by ``rover-cosim run --out``.
    out_dir : path
    fmt, path, dpi
        As for :func:`plot_run`.
    log : callable, optional
        ``log(line)`` for the note.

    Returns
    -------
    list of Path : the files written, as :func:`plot_run` returns them.

    Raises
    ------
    PlotError
        Results that cannot be drawn, or an option out of range.
    rover_cosim.errors.OutputPathError
        ``out_dir`` cannot be made or written.
    """
    from .outputs import output_folder

    output_folder(out_dir, create=False)
    run = Run.from_csv(results)
    if not run.metadata and path is None and log is not None:
        log(NO_SIDECAR)
    return plot_run(run, out_dir, fmt=fmt, path=path, dpi=dpi)
