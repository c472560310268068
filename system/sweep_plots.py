"""Figures of a sweep's summary: tracking error over the grid (matplotlib, Agg backend).

* no grid parameter: max and RMS error per path (bars);
* one: error against the parameter, one line per path (max solid, RMS dashed);
* two or more: heat maps over the first two parameters, one column per path,
  max error above and RMS below, each on its own colour scale (logarithmic when it spans a decade or more); with more than two
  parameters each cell shows the best (smallest) value over the others.

Failed cases are drawn as grey cells (heat maps) or red crosses on the axis (lines).
"""
import math
from pathlib import Path

#: Paper symbols for the parameters people sweep.
SYMBOLS = {
    "controller.omega_n": "ω_n", "controller.zeta": "ζ", "controller.tau": "τ", "controller.k_p": "k_p",
    "controller.v_des": "v_des", "plant.b": "b", "plant.v_max": "v_max", "controller.b": "b",
    "controller.v_max": "v_max",
}


def label(key, units):
    unit = units.get(key) or "–"
    symbol = SYMBOLS.get(key)
    if symbol == key.partition(".")[2]:
        symbol = None
    return f"{key}" + (f" ({symbol})" if symbol else "") + f" [{unit}]"


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _ok(row, metric):
    return row["status"] == "complete" and math.isfinite(row[metric])


def _floor(values):
    positive = [v for v in values if v > 0]
    return min(positive) if positive else 1e-16


def plot_summary(rows, plan, out_dir):
    """Draw ``out_dir/errors.png`` from summary rows; return the list of files written."""
    out = Path(out_dir) / "errors.png"
    keys = list(plan.grid)
    if not rows:
        return []
    plt = _pyplot()
    if len(keys) == 0:
        fig = _bars(plt, rows, plan)
    elif len(keys) == 1:
        fig = _lines(plt, rows, plan, keys[0])
    else:
        fig = _maps(plt, rows, plan, keys)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return [out]


def _bars(plt, rows, plan):
    fig, ax = plt.subplots(figsize=(6, 4), layout="constrained")
    xs = range(len(plan.paths))
    for offset, metric, name in ((-0.2, "max_error_m", "max"), (0.2, "rms_error_m", "RMS")):
        values = [next((r[metric] for r in rows if r["path"] == p and _ok(r, metric)), float("nan"))
                  for p in plan.paths]
        ax.bar([x + offset for x in xs], values, width=0.4, label=f"{name} |p − p_d|")
    ax.set_xticks(list(xs), [f"path {p}" for p in plan.paths])
    ax.set_yscale("log")
    ax.set_ylabel("tracking error [m]")
    ax.legend()
    ax.set_title("Tracking error per path")
    return fig


def _lines(plt, rows, plan, key):
    fig, ax = plt.subplots(figsize=(7, 4.5), layout="constrained")
    values = plan.grid[key]
    if all(v > 0 for v in values) and max(values) / min(values) >= 10:
        ax.set_xscale("log")
    failed_x = []
    for i, path in enumerate(plan.paths):
        mine = sorted((r for r in rows if r["path"] == path), key=lambda r: r[key])
        colour = f"C{i}"
        for metric, style, name in (("max_error_m", "-o", "max"), ("rms_error_m", "--s", "RMS")):
            pts = [(r[key], r[metric]) for r in mine if _ok(r, metric)]
            if pts:
                ax.plot(*zip(*pts), style, color=colour, markersize=4, label=f"path {path}, {name}")
        failed_x += [r[key] for r in mine if r["status"] != "complete"]
    ax.set_yscale("log")
    if failed_x:
        ax.plot(failed_x, [0.0] * len(failed_x), "x", color="red", markersize=9, clip_on=False,
                transform=ax.get_xaxis_transform(), label="failed case")
    ax.set_xlabel(label(key, plan.units))
    ax.set_ylabel("tracking error |p − p_d| [m]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small")
    ax.set_title(f"Tracking error over {key}")
    return fig


def _maps(plt, rows, plan, keys):
    import numpy as np
    from matplotlib.colors import LogNorm, Normalize

    kx, ky = keys[0], keys[1]
    xs, ys = plan.grid[kx], plan.grid[ky]
    rest = keys[2:]
    metrics = (("max_error_m", "max tracking error [m]"), ("rms_error_m", "RMS tracking error [m]"))
    n = len(plan.paths)
    fig, axes = plt.subplots(2, n, figsize=(1.2 + 4.2 * n, 7.5), squeeze=False, layout="constrained")
    for r, (metric, name) in enumerate(metrics):
        grids = {}
        for path in plan.paths:
            z = np.full((len(ys), len(xs)), np.nan)
            failed = np.zeros_like(z, dtype=bool)
            for row in rows:
                if row["path"] != path:
                    continue
                j, i = ys.index(row[ky]), xs.index(row[kx])
                if _ok(row, metric):
                    z[j, i] = row[metric] if np.isnan(z[j, i]) else min(z[j, i], row[metric])
                else:
                    failed[j, i] = True
            grids[path] = (z, failed & np.isnan(z))
        for c, path in enumerate(plan.paths):
            ax = axes[r][c]
            z, failed = grids[path]
            # One colour scale per panel: paths differ by decades, a grid point by less.
            finite = z[np.isfinite(z)].ravel()
            lo = _floor(finite)
            hi = max(finite.max() if finite.size else 1.0, lo * 1.001)
            # Log scale where the errors span a decade or more; linear otherwise.
            norm = LogNorm(vmin=lo, vmax=hi) if hi >= 10 * lo else Normalize(vmin=lo, vmax=hi)
            ax.set_facecolor("0.8")      # failed and missing cells
            image = ax.imshow(np.clip(z, lo, None), norm=norm, cmap="viridis", origin="lower", aspect="auto")
            for j in range(len(ys)):
                for i in range(len(xs)):
                    if failed[j, i]:
                        ax.text(i, j, "failed", ha="center", va="center", fontsize=8, color="black")
                    elif np.isfinite(z[j, i]) and len(xs) * len(ys) <= 64:
                        ax.text(i, j, f"{z[j, i]:.2e}", ha="center", va="center", fontsize=7,
                                color="white" if norm(max(z[j, i], lo)) < 0.6 else "black")
            ax.set_xticks(range(len(xs)), [f"{v:g}" for v in xs])
            ax.set_yticks(range(len(ys)), [f"{v:g}" for v in ys])
            ax.set_xlabel(label(kx, plan.units))
            ax.set_ylabel(label(ky, plan.units))
            ax.set_title(f"path {path}: {name.split(' [')[0]}", fontsize=10)
            fig.colorbar(image, ax=ax, label=name, shrink=0.9)
    title = "Tracking error over the grid"
    if rest:
        title += f" (each cell: best over {', '.join(rest)})"
    fig.suptitle(title)
    return fig
