"""An animation of one run: the rover as a body with its heading and wheel commands, the path, the trail.

    rover-cosim animate RUN.csv --out run.gif [--frames N] [--fps N] [--dpi N]

Each frame has two panels:

- **the field**: the desired path (dashed, whole), the trail the rover has
  driven so far, the desired point now (a cross), and the rover at its pose;
- **the rover, close up**: a window of ``CLOSE_UP_HALF_WIDTH`` m around the
  rover that follows it.  The body is drawn to the scale of the plant's wheel
  base b (from the sidecar; the paper's 0.277 m without one), with its two
  tracks, a heading arrow, and an arrow on each track for the wheel command
  (``v_L_cmd``, ``v_R_cmd``; the applied ``v_L``, ``v_R`` if the run has no
  commands), a command of v_max reaching ``ARROW_AT_V_MAX`` m.  The desired
  point and the position error are drawn too.

Frames are spread evenly over the run's time (the nearest recorded row), so a
GIF plays the whole run in ``frames / fps`` seconds whatever its length.
Files are written atomically (:class:`rover_cosim.results.atomic_file`), and the
same run gives the same bytes: the GIF is assembled here from the rendered
frames, with no timestamp.  ``.mp4`` needs ffmpeg on PATH.
"""
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np

from .options import ANIMATION
from .plots import COLORS, PAPER_V_MAX, PlotError, Run, _style

#: What an animation needs from a results file.
REQUIRED = ("time", "x", "y", "theta", "x_d", "y_d")
#: The wheel columns drawn, in order of preference.
WHEEL_COLUMNS = (("v_L_cmd", "v_R_cmd", "command"), ("v_L", "v_R", "applied"))
#: The paper's wheel base (m), used when a results file has no sidecar.
PAPER_B = 0.277
#: Half the width of the close-up window, m.
CLOSE_UP_HALF_WIDTH = 0.45
#: Length of a wheel arrow for a command of v_max, m.
ARROW_AT_V_MAX = 0.3
#: Body length over wheel base (the drawing; the kinematics need only b).
BODY_LENGTH_OVER_B = 0.85
#: Bounds of the options, and their defaults (in rover_cosim.options, which the CLI reads).
FRAMES_RANGE, FPS_RANGE, DPI_RANGE = ANIMATION["frames"], ANIMATION["fps"], ANIMATION["dpi"]
FORMATS = ANIMATION["formats"]
DEFAULTS = ANIMATION["defaults"]
FIGURE_SIZE = (8.0, 4.2)   # inches


class AnimationError(PlotError):
    """A results file or option that cannot be animated (one line)."""


def check_options(out, frames, fps, dpi):
    """Refuse an output name or a number out of range, before any work (one line each)."""
    suffix = Path(out).suffix.lower()
    if suffix not in FORMATS:
        raise AnimationError(f"--out {str(out)!r}: the file name must end in {' or '.join(FORMATS)}")
    for name, value, (low, high) in (("--frames", frames, FRAMES_RANGE), ("--fps", fps, FPS_RANGE),
                                     ("--dpi", dpi, DPI_RANGE)):
        if not low <= value <= high:
            raise AnimationError(f"{name} {value} is out of range: must be in {low}..{high}")
    if suffix == ".mp4" and shutil.which("ffmpeg") is None:
        raise AnimationError(f"--out {str(out)!r}: an .mp4 needs ffmpeg, which is not on PATH; "
                             f"write a .gif, or install ffmpeg")


def frame_rows(t, frames):
    """Indices of the rows shown in each frame: the rows nearest to ``frames`` evenly spaced times."""
    times = np.linspace(t[0], t[-1], frames)
    right = np.clip(np.searchsorted(t, times), 1, len(t) - 1)
    left = right - 1
    nearer_left = (times - t[left]) <= (t[right] - times)
    return np.where(nearer_left, left, right)


def _wheels(run):
    for left, right, kind in WHEEL_COLUMNS:
        if left in run.columns and right in run.columns:
            return run[left], run[right], kind
    return None, None, None


def _wheel_base(run):
    try:
        b = float(run.metadata["parameters"]["plant"]["b"])
    except (KeyError, TypeError, ValueError):
        return PAPER_B
    return b if math.isfinite(b) and b > 0 else PAPER_B


def body_outline(x, y, theta, b):
    """Corners (5 x 2, closed) of the body and of each track (two 5 x 2 arrays) at pose (x, y, theta)."""
    length = BODY_LENGTH_OVER_B * b
    track = 0.18 * b
    c, s = math.cos(theta), math.sin(theta)

    def box(x0, x1, y0, y1):
        local = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]])
        return np.column_stack((x + c * local[:, 0] - s * local[:, 1], y + s * local[:, 0] + c * local[:, 1]))

    half = length / 2
    body = box(-half, half, -b / 2 + track / 2, b / 2 - track / 2)
    left = box(-half, half, b / 2 - track / 2, b / 2 + track / 2)
    right = box(-half, half, -b / 2 - track / 2, -b / 2 + track / 2)
    return body, left, right


def _title(run):
    meta = run.metadata
    parts = []
    if meta.get("path"):
        parts.append(f"path {meta['path']}")
    fmus = meta.get("fmus")
    controller = fmus.get("controller") if isinstance(fmus, dict) else None
    name = controller.get("path") if isinstance(controller, dict) else None
    if isinstance(name, str) and name:
        parts.append(Path(name).stem[:60])
    return ", ".join(parts)


class _Scene:
    """The figure and the artists that each frame moves.

    Everything that does not move (axes, grid, the desired path on the field)
    is drawn once; each frame restores that background and draws only the
    moving artists on it (blitting), about ten times cheaper than a full draw.
    The close-up is drawn in coordinates relative to the rover, so its axes
    never move either.
    """

    def __init__(self, run, dpi):
        import matplotlib.pyplot as plt
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        self.run = run
        self.t = run["time"]
        self.x, self.y, self.theta = run["x"], run["y"], run["theta"]
        self.xd, self.yd = run["x_d"], run["y_d"]
        self.vl, self.vr, self.wheel_kind = _wheels(run)
        self.b = _wheel_base(run)
        self.v_max = run.v_max or PAPER_V_MAX
        self.heading = _title(run)

        self.fig = plt.figure(figsize=FIGURE_SIZE, dpi=dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        self.field, self.close = self.fig.subplots(1, 2)
        self._draw_static()
        self._make_artists()
        self.canvas.draw()
        self.background = self.canvas.copy_from_bbox(self.fig.bbox)

    def _draw_static(self):
        field, close = self.field, self.close
        for ax in (field, close):
            ax.set_aspect("equal", adjustable="box")
        field.plot(self.xd, self.yd, "--", color=COLORS["desired"], lw=0.9, label="desired path")
        xs = np.concatenate((self.x, self.xd))
        ys = np.concatenate((self.y, self.yd))
        pad = 0.08 * max(np.ptp(xs), np.ptp(ys), 4 * self.b) + self.b
        field.set_xlim(xs.min() - pad, xs.max() + pad)
        field.set_ylim(ys.min() - pad, ys.max() + pad)
        field.set_xlabel("x (m)", labelpad=1)
        field.set_ylabel("y (m)")
        field.set_title("the field")
        half = CLOSE_UP_HALF_WIDTH
        close.set_xlim(-half, half)
        close.set_ylim(-half, half)
        close.set_xlabel("x from the rover (m)")
        close.set_ylabel("y from the rover (m)")
        close.set_title("the rover, close up")

    def _make_artists(self):
        field, close = self.field, self.close
        self.moving = []

        def moving(artist):
            artist.set_animated(True)
            self.moving.append(artist)
            return artist

        self.trail = moving(field.plot([], [], color=COLORS["actual"], lw=1.6, label="driven")[0])
        self.target = moving(field.plot([], [], "x", color=COLORS["desired"], ms=7, mew=1.6, label="desired now")[0])
        self.body_far = moving(field.fill([], [], color=COLORS["actual"])[0])
        field.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=3, fontsize=7, frameon=False)
        self.close_path = moving(close.plot([], [], "--", color=COLORS["desired"], lw=0.9)[0])
        self.close_trail = moving(close.plot([], [], color=COLORS["actual"], lw=1.2, alpha=0.6)[0])
        self.body = moving(close.fill([], [], color="#9db6de", ec=COLORS["actual"], lw=1.2)[0])
        self.track_l = moving(close.fill([], [], color="0.35")[0])
        self.track_r = moving(close.fill([], [], color="0.35")[0])
        self.error_line = moving(close.plot([], [], ":", color=COLORS["desired"], lw=1)[0])
        self.close_target = moving(close.plot([], [], "x", color=COLORS["desired"], ms=9, mew=2)[0])
        self.arrows = [moving(self._arrow(COLORS[c], w)) for c, w in (("desired", 1.4), ("v_L", 2.0), ("v_R", 2.0))]
        self.text = moving(close.text(0.02, 0.98, "", transform=close.transAxes, fontsize=7, va="top",
                                      family="monospace", bbox={"fc": "white", "ec": "0.8", "alpha": 0.85}))
        self.title = moving(self.fig.text(0.5, 0.97, "", ha="center", va="top", fontsize=9))

    def _arrow(self, color, width):
        from matplotlib.patches import FancyArrowPatch

        return self.close.add_patch(FancyArrowPatch((0, 0), (0, 0), arrowstyle="-|>", color=color, lw=width,
                                                    shrinkA=0, shrinkB=0, mutation_scale=10))

    def draw(self, i):
        """Move every artist to row i, relative to the rover in the close-up."""
        x, y, th = float(self.x[i]), float(self.y[i]), float(self.theta[i])
        xd, yd = float(self.xd[i]), float(self.yd[i])
        body, left, right = body_outline(x, y, th, self.b)
        self.trail.set_data(self.x[:i + 1], self.y[:i + 1])
        self.target.set_data([xd], [yd])
        self.body_far.set_xy(body)
        near = slice(max(0, i - len(self.t) // 4), None)
        self.close_path.set_data(self.xd[near] - x, self.yd[near] - y)
        self.close_trail.set_data(self.x[near][: i + 1 - near.start] - x, self.y[near][: i + 1 - near.start] - y)
        offset = np.array([x, y])
        self.body.set_xy(body - offset)
        self.track_l.set_xy(left - offset)
        self.track_r.set_xy(right - offset)
        self.close_target.set_data([xd - x], [yd - y])
        self.error_line.set_data([0.0, xd - x], [0.0, yd - y])
        c, s = math.cos(th), math.sin(th)
        nose = 0.5 * BODY_LENGTH_OVER_B * self.b + 0.06
        heading, left_arrow, right_arrow = self.arrows
        heading.set_positions((0.0, 0.0), (nose * c, nose * s))
        lines = [f"t     {self.t[i]:9.3f} s", f"error {math.hypot(x - xd, y - yd):9.2e} m"]
        for arrow, values, side in ((left_arrow, self.vl, +1), (right_arrow, self.vr, -1)):
            if values is None:
                arrow.set_visible(False)
                continue
            ox, oy = -s * side * self.b / 2, c * side * self.b / 2
            length = ARROW_AT_V_MAX * float(values[i]) / self.v_max
            arrow.set_positions((ox, oy), (ox + length * c, oy + length * s))
        if self.vl is not None:
            lines += [f"v_L   {float(self.vl[i]):+8.4f} m/s (blue)", f"v_R   {float(self.vr[i]):+8.4f} m/s (red)",
                      f"({self.wheel_kind}s; limit {self.v_max:g})"]
        self.text.set_text("\n".join(lines))
        head = f"{self.heading}, " if self.heading else ""
        self.title.set_text(f"{head}t = {self.t[i]:.2f} s of {self.t[-1]:.2f} s")

    def rgb(self):
        """The frame as an (H, W, 3) uint8 array: the background, then the moving artists."""
        self.canvas.restore_region(self.background)
        for artist in self.moving:
            artist.axes.draw_artist(artist) if artist.axes is not None else self.fig.draw_artist(artist)
        return np.asarray(self.canvas.buffer_rgba())[:, :, :3].copy()

    def close_figure(self):
        import matplotlib.pyplot as plt

        plt.close(self.fig)


def render_frames(run, frames, dpi):
    """Yield each frame of ``run`` as an (H, W, 3) uint8 array."""
    with _style():
        scene = _Scene(run, dpi)
        try:
            for i in frame_rows(scene.t, frames):
                scene.draw(int(i))
                yield scene.rgb()
        finally:
            scene.close_figure()


def _write_gif(frames, out, fps):
    from PIL import Image

    from .results import atomic_file

    images, palette = [], None
    for frame in frames:   # one palette, from the first frame: the colours never change
        image = Image.fromarray(frame)
        palette = palette or image.quantize(colors=128, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
        images.append(image.quantize(palette=palette, dither=Image.Dither.NONE))
    with atomic_file(out, "wb") as f:
        images[0].save(f, format="GIF", save_all=True, append_images=images[1:], duration=round(1000 / fps),
                       loop=0, optimize=False, disposal=1)
    return len(images)


def _write_mp4(frames, out, fps):
    from .results import atomic_file

    count = 0
    with atomic_file(out, "wb") as f:
        ffmpeg = None
        try:
            for frame in frames:
                if ffmpeg is None:
                    height, width = frame.shape[:2]
                    ffmpeg = subprocess.Popen(
                        ["ffmpeg", "-loglevel", "error", "-y", "-f", "rawvideo", "-pix_fmt", "rgb24",
                         "-s", f"{width}x{height}", "-r", str(fps), "-i", "-", "-vf",
                         "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-pix_fmt", "yuv420p", "-f", "mp4",
                         "-movflags", "frag_keyframe+empty_moov", "pipe:1"],
                        stdin=subprocess.PIPE, stdout=f, stderr=subprocess.PIPE)
                ffmpeg.stdin.write(frame.tobytes())
                count += 1
            ffmpeg.stdin.close()
            error = ffmpeg.stderr.read().decode(errors="replace").strip()
            if ffmpeg.wait() != 0:
                raise AnimationError(f"ffmpeg failed writing {str(out)!r}: {error.splitlines()[-1] if error else 'no message'}")
        finally:
            if ffmpeg is not None and ffmpeg.poll() is None:
                ffmpeg.kill()
                ffmpeg.wait()
    return count


def animate(results, out, frames=DEFAULTS["frames"], fps=DEFAULTS["fps"], dpi=DEFAULTS["dpi"]):
    """Write an animation of the run in ``results`` (a CSV path or a :class:`rover_cosim.plots.Run`) to ``out``.

    Returns the number of frames written.
    """
    check_options(out, frames, fps, dpi)
    run = results if isinstance(results, Run) else Run.from_csv(results)
    missing = [c for c in REQUIRED if c not in run.columns]
    if missing:
        raise AnimationError(f"{run.source or 'results'}: missing column(s) {', '.join(missing)}; "
                             f"an animation needs {', '.join(REQUIRED)}")
    writer = _write_mp4 if Path(out).suffix.lower() == ".mp4" else _write_gif
    return writer(render_frames(run, frames, dpi), out, fps)


def animate_file(results, out, frames=DEFAULTS["frames"], fps=DEFAULTS["fps"], dpi=DEFAULTS["dpi"]):
    """Write the animation of the results file ``results`` to ``out``, as ``rover-cosim animate`` does.

    The options and ``out`` (and the folder it goes in) are checked before
    anything is read; then :func:`animate` writes it.

    Returns
    -------
    (pathlib.Path, int)
        The file written, and the number of frames in it.

    Raises
    ------
    AnimationError
        An option out of range, a name that is neither .gif nor .mp4, results without the columns needed.
    rover_cosim.errors.OutputPathError
        ``out`` cannot be written.
    """
    from .outputs import results_file

    check_options(out, frames, fps, dpi)
    out = results_file(out, create=False)
    return out, animate(results, out, frames=frames, fps=fps, dpi=dpi)
