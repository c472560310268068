"""rover-cosim command line: argument parsing and messages only.

Each command's work is a function of the module that owns it (run:
rover_cosim.run_command.run_config and run_ssp; export: rover_cosim.export.export_case;
sweep: rover_cosim.sweep.sweep_grid; report: rover_cosim.report.make_report; benchmark:
rover_cosim.benchmark.make_benchmark; build: rover_cosim.build_command.build; plot,
animate: rover_cosim.plots.plot_file, rover_cosim.animate.animate_file); here the options
become their arguments, and what they return or raise becomes lines and an exit status.

Every user error is one line on stderr and a non-zero exit: 2 for usage errors
(bad options, bad files, bad parameters), 1 for a simulation that failed.
"""
import argparse
import logging
import math
import os
import sys
from pathlib import Path

from . import __version__

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


class UsageError(Exception):
    pass


#: The stop-signal watch of the running command, see rover_cosim.signals.
_STOP = {}


class _Parser(argparse.ArgumentParser):
    """argparse, refusing abbreviated options, and naming the subcommand and the closest option on a typo."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("allow_abbrev", False)   # `--time 1` must not be taken for --time-scale
        super().__init__(*args, **kwargs)

    def error(self, message):
        raise UsageError(f"{self.prog}: {message}")

    def parse_args(self, args=None, namespace=None):
        args, extras = self.parse_known_args(args, namespace)
        if extras:
            sub = self._subparser(args)
            parser = sub or self
            unknown = extras[0]
            options = [o for action in parser._actions for o in action.option_strings]
            import difflib
            typed = unknown.partition("=")[0]
            close = []
            if typed.startswith("--"):   # an abbreviation first (they are refused), then a typing error
                close = [o for o in options if o.startswith(typed)] or \
                    difflib.get_close_matches(typed, options, n=1, cutoff=0.6)
            hint = f"; did you mean {' or '.join(close)}?" if close else f"; see {parser.prog} --help"
            raise UsageError(f"{parser.prog}: unrecognized argument{'s' if len(extras) > 1 else ''}: "
                             f"{' '.join(extras)}{hint}")
        return args

    def _subparser(self, args):
        for action in self._actions:
            if isinstance(action, argparse._SubParsersAction):
                return action.choices.get(getattr(args, action.dest, None))
        return None


def _float(text):
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None


def _unpack_limit(text):
    from .archive import parse_unpack_limit_mib

    try:
        return parse_unpack_limit_mib(text, what="", error=ValueError)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc).strip()) from None


def _seconds(text):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"{text} is out of range: must be a finite number of seconds > 0")
    return value


def _time_scale(text):
    if text == "auto":
        return "auto"
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is neither a number nor 'auto'") from None


def _path(text):
    """--path of run and export: I, II, III, or a FILE.csv path table (read and checked by prepare)."""
    from rover_models.trajectories import PATHS, TABLE_COLUMNS

    if text in PATHS or text.lower().endswith(".csv"):
        return text
    raise argparse.ArgumentTypeError(f"invalid choice: {text!r} (choose from {', '.join(PATHS)}, or give a FILE.csv "
                                     f"path table with the columns {','.join(TABLE_COLUMNS)})")


def _paths(text):
    from .scenario import ConfigError
    from .sweep import parse_paths

    try:
        return parse_paths(text)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc).partition(": ")[2]) from None


def _add_run_options(p, several_paths=False, export=False):
    from rover_models.trajectories import PATHS

    g = p.add_argument_group("case")
    if several_paths:
        g.add_argument("--path", default=["I"], type=_paths, metavar="I,II,III,FILE.csv",
                       help="desired trajectories, comma-separated: paths I-III, eq. (22)-(24), or FILE.csv path "
                            "tables with the columns time,x_d,y_d (default: I)")
    else:
        g.add_argument("--path", default="I", type=_path, metavar="{" + ",".join(PATHS) + "}|FILE.csv",
                       help="desired trajectory: I, II, III, eq. (22)-(24), or a FILE.csv path table with the "
                            "columns time,x_d,y_d (s, m, m; any sampling; interpolated by a C2 cubic spline, "
                            "periodic when the last row equals the first) (default: I)")
    g.add_argument("--time-scale", default="auto", type=_time_scale, metavar="S|auto",
                   help="p_d(t) = P(t/S); 1 is the paper as printed (a table: its own times); 'auto' (default) "
                        "picks the smallest S keeping both wheels within 90%% of v_max")
    g.add_argument("--guidance", default="tracking", choices=["paper", "tracking"],
                   help="paper: eq. (25) as printed; tracking (default): velocity field with feed-forward")
    g.add_argument("--start", default="reference", choices=["reference", "rest"],
                   help="reference (default): on the path, heading along it, wheels at the path's own "
                        "speeds; rest: same pose, wheels at 0")
    g.add_argument("--set", action="append", default=[], metavar="INSTANCE.PARAM=VALUE",
                   help="set an FMU parameter (instances: plant, controller); repeatable; applied after --start")
    g = p.add_argument_group("simulation")
    g.add_argument("--stop-time", type=_float, metavar="T", help="stop time, s (default: one period of the scaled path)")
    # default None, read as 0.001, so that `run --system` can tell an explicit --step
    g.add_argument("--step", type=_float, metavar="H", help="communication step, s (default: 0.001)")
    if export:
        g.add_argument("--output-interval", type=_float, metavar="DT",
                       help="refused: neither OSP nor SSP has a place for an output interval")
        g.add_argument("--algorithm", default=None, choices=["gauss-seidel", "jacobi"],
                       help="jacobi (default): the files describe a fixed-step Jacobi co-simulation; "
                            "gauss-seidel is refused")
    else:
        g.add_argument("--output-interval", type=_float, metavar="DT",
                       help="recording interval, s; a whole multiple of --step (default: about 2000 rows)")
        g.add_argument("--algorithm", default="gauss-seidel", choices=["gauss-seidel", "jacobi"],
                       help="master algorithm (default: gauss-seidel)")
    g = p.add_argument_group("FMUs")
    g.add_argument("--plant", type=Path, metavar="FMU", help="plant FMU (default: build/fmus/RoverPlant.fmu, built if missing)")
    g.add_argument("--controller", type=Path, metavar="FMU",
                   help="controller FMU with the IntegralController ports (default: build/fmus/IntegralController.fmu)")
    g.add_argument("--unpack-limit", type=_unpack_limit, metavar="MIB",
                   help="largest size an FMU or SSP may unpack to, MiB (default 256, or $ROVER_COSIM_UNPACK_LIMIT_MIB); "
                        "beyond 1 MiB a member may expand at most 200:1 whatever the limit (zip bombs)")


def build_parser():
    from .options import SWEEP_MAX_CASES

    parser = _Parser(prog="rover-cosim",
                     description="Co-simulate the Sharaf-Raheem-Majeed integral controller and the Rover 5 "
                                 "kinematics as FMI 2.0 co-simulation FMUs (the paper's Figure 3).")
    parser.add_argument("--version", action="version", version=f"rover-cosim {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="show FMU log messages")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    p = sub.add_parser("build", help="build rover-cosim's FMUs, or your own from a pythonfmu slave script",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="Build FMUs with pythonfmu, byte-reproducibly.\n\n"
                                   "  rover-cosim build [--out DIR]\n"
                                   "      rover-cosim's seven FMUs (plant, four controllers, trajectory source,\n"
                                   "      pose sensor) into DIR.\n"
                                   "  rover-cosim build SCRIPT.py [--out DIR]\n"
                                   "      your script's one slave class (a pythonfmu.Fmi2Slave subclass, or a\n"
                                   "      rover_fmi.TableSlave) into DIR/<ClassName>.fmu, with what rover-cosim's\n"
                                   "      own FMUs have: the loader for non-Python hosts and threads, a complete\n"
                                   "      ModelStructure (dependencies as declared with rover_fmi.declare's\n"
                                   "      depends_on, else on every input), units declared with its units, and\n"
                                   "      the local modules the script imports. An existing file is replaced\n"
                                   "      atomically. See docs/INTERFACE.md, 'Your own FMU from a Python class'.\n"
                                   "  rover-cosim build --fmi 3 [SCRIPT.py] [--out DIR]\n"
                                   "      the same as FMI 3.0 FMUs (pythonfmu3; default DIR build/fmus3), plus\n"
                                   "      RoverPlantME, the plant for model exchange; a script's class is then a\n"
                                   "      pythonfmu3 Fmi3Slave or a rover_fmi.TableSlave. See docs/INTERFACE.md,\n"
                                   "      'FMI 3.0 editions'.")
    p.add_argument("script", nargs="?", type=Path, metavar="SCRIPT.py",
                   help="a pythonfmu slave script to build (default: rover-cosim's own FMUs)")
    p.add_argument("--out", type=Path, metavar="DIR",
                   help="output folder (default: build/fmus, with --fmi 3 build/fmus3)")
    p.add_argument("--fmi", choices=("2", "3"), default="2",
                   help="FMI version (default: 2): 3 builds FMI 3.0 editions with pythonfmu3 (pip install "
                        "'rover-cosim[fmi3]'), rover-cosim's own plus RoverPlantME (model exchange), or a "
                        "pythonfmu3 Fmi3Slave script")

    p = sub.add_parser("run", help="run one co-simulation of Figure 3",
                       description="Run trajectory source -> controller FMU -> plant FMU -> controller, "
                                   "print a summary and optionally write a CSV with a JSON sidecar.")
    _add_run_options(p)
    p.add_argument("--out", type=Path, metavar="FILE.csv",
                   help="stream the results here (and write FILE.json beside it); its folder is created if "
                        "missing, with its parents")
    p.add_argument("--timeout", type=_seconds, metavar="SECONDS",
                   help="stop the run when it has taken this long (wall clock): it fails, keeping its rows")
    p.add_argument("--system", type=Path, metavar="FILE.ssp",
                   help="run this SSP (e.g. from `rover-cosim export --format ssp`) instead of --path/--plant/...: "
                        "FMUs, parameters, connections, step and stop time come from the file; "
                        "--step, --stop-time, --set, --algorithm, --output-interval still apply")

    p = sub.add_parser("export", help="write Figure 3 as an OSP or SSP system for other tools",
                       description="Write trajectory, controller and plant FMUs with every resolved parameter "
                                   "and the connections as an Open Simulation Platform folder "
                                   "(OspSystemStructure.xml beside the FMUs) or an SSP 1.0 archive.")
    _add_run_options(p, export=True)
    p.add_argument("--format", required=True, choices=["osp", "ssp"], help="osp: a folder; ssp: a .ssp file")
    p.add_argument("--out", type=Path, required=True, metavar="DIR|FILE.ssp",
                   help="folder for --format osp, .ssp file for --format ssp")
    p.add_argument("--trajectory", type=Path, metavar="FMU",
                   help="trajectory source FMU (default: build/fmus/TrajectorySource.fmu, built if missing)")
    _add_check_parser(sub)
    _add_plot_parser(sub)
    _add_animate_parser(sub)
    _add_report_parser(sub)
    _add_benchmark_parser(sub)

    p = sub.add_parser("sweep", help="run many co-simulations over a parameter grid, in parallel",
                       description="Run the cartesian product of --path and every --grid, locally in a process "
                                   "pool or on a Dask cluster; write DIR/summary.csv and plots. Finished cases "
                                   "are cached in DIR: a rerun recomputes nothing.")
    _add_run_options(p, several_paths=True)
    g = p.add_argument_group("sweep")
    g.add_argument("--grid", action="append", default=[], metavar="INSTANCE.PARAM=V1,V2,...",
                   help="sweep an FMU parameter over these values; repeatable (their cartesian product)")
    g.add_argument("--out", type=Path, required=True, metavar="DIR",
                   help="summary.csv, plots, and the case cache (rerunning into DIR recomputes nothing); created "
                        "if missing, with its parents; one sweep at a time writes into it")
    g.add_argument("--timeout", type=_seconds, metavar="SECONDS",
                   help="per case: a case that has taken this long (wall clock) is a failed row")
    g.add_argument("--workers", type=int, metavar="N",
                   help="local worker processes, or LocalCluster workers with --dask local (default: every core)")
    g.add_argument("--dask", metavar="ADDRESS",
                   help="run on the Dask scheduler at ADDRESS (e.g. tcp://host:8786), or 'local' for a "
                        "LocalCluster; needs pip install 'rover-cosim[distributed]'")
    g.add_argument("--max-cases", type=_max_cases, metavar="N",
                   help=f"run up to N cases (default {SWEEP_MAX_CASES}); more are refused, saying what they would "
                        "take: a file in DIR/cache/ per case, a summary.csv row, memory for the summary")
    g.add_argument("--keep-results", action="store_true", help="also write DIR/results/CASE_ID.csv per case")
    g.add_argument("--no-plots", action="store_true", help="do not draw DIR/*.png")
    return parser


def _bounded(name, low, high):
    def parse(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"{value} is out of range: must be in {low}..{high}")
        return value
    parse.__name__ = name
    return parse


_dpi = _bounded("dpi", 20, 600)


def _max_cases(text):
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} is out of range: must be a whole number >= 1")
    return value


def _add_check_parser(sub):
    p = sub.add_parser("check", help="check an FMU against the port contract of its role in Figure 3",
                       description="Check an FMU against the contract of a controller, plant, trajectory source or "
                                   "pose sensor (docs/INTERFACE.md): its ports (names, causality, type, unit), the "
                                   "feed-through it declares and the one it has (inputs set after initialization, "
                                   "outputs read without a step), its initial outputs, and 1 s in the Figure 3 loop "
                                   "with rover-cosim's own parts in the other roles (h = 1 ms). One line per "
                                   "finding; exit 0 when it conforms, 1 when it does not, 2 for usage errors.")
    p.add_argument("fmu", type=Path, metavar="FMU", help="the FMU file")
    p.add_argument("--role", choices=["controller", "plant", "trajectory", "sensor"],
                   help="the role to check it against (default: inferred from its ports)")


def _add_plot_parser(sub):
    from rover_models.trajectories import PATHS

    from .options import DEFAULT_DPI, FIGURE_FORMATS as FORMATS

    p = sub.add_parser("plot", help="draw the paper's seven figures and an overview page for one run",
                       description="Draw Figs. 4-10 (path I), 11-17 (II) or 18-24 (III) and a one-page overview "
                                   "from a results CSV written by 'rover-cosim run --out'. The path and the wheel "
                                   "limit come from the JSON sidecar; without one, --path names the figures "
                                   "(else they carry no figure numbers) and the limit is the paper's 0.27778 m/s.")
    p.add_argument("results", type=Path, metavar="RESULTS.csv", help="results file (its FILE.json sidecar is read too)")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    p.add_argument("--format", default="png", choices=list(FORMATS), help="file format (default: png)")
    p.add_argument("--path", choices=list(PATHS), help="path of the run, if the results have no sidecar")
    p.add_argument("--dpi", type=_dpi, default=DEFAULT_DPI, metavar="N", help=f"PNG resolution (default: {DEFAULT_DPI})")


def _add_animate_parser(sub):
    from .options import ANIMATION

    d = ANIMATION["defaults"]
    p = sub.add_parser("animate", help="animate one run: the rover, its heading and wheel commands, path and trail",
                       description="Write a GIF (or an MP4, with ffmpeg on PATH) of a run written by "
                                   "'rover-cosim run --out': the rover as a body with its heading and wheel "
                                   "commands, the desired path, the desired point and the trail, with a close-up "
                                   "that follows the rover. The frames are spread evenly over the run's time.")
    p.add_argument("results", type=Path, metavar="RESULTS.csv", help="results file (its FILE.json sidecar is read too)")
    p.add_argument("--out", type=Path, required=True, metavar="FILE.gif|FILE.mp4", help="the animation to write")
    p.add_argument("--frames", type=_bounded("frames", *ANIMATION["frames"]), default=d["frames"], metavar="N",
                   help=f"frames, spread evenly over the run (default: {d['frames']}; "
                        f"{ANIMATION['frames'][0]}..{ANIMATION['frames'][1]})")
    p.add_argument("--fps", type=_bounded("fps", *ANIMATION["fps"]), default=d["fps"], metavar="N",
                   help=f"frames per second when played (default: {d['fps']})")
    p.add_argument("--dpi", type=_bounded("dpi", *ANIMATION["dpi"]), default=d["dpi"], metavar="N",
                   help=f"resolution; the frame is 8 x 4.2 inches (default: {d['dpi']}, i.e. 640 x 336 pixels)")


def _add_report_parser(sub):
    from rover_models.trajectories import PATHS

    from .options import DEFAULT_DPI, FIGURE_FORMATS as FORMATS, REPORT_OUT as DEFAULT_OUT

    p = sub.add_parser("report", help="run every case of the paper and write the reproduction report",
                       description="Run paths I-III as printed (a), with the printed law (b) and tracking (c); draw "
                                   "the paper's Figs. 4-24 for (a) and (c) and an overview page per case; write "
                                   "results.json and REPRODUCTION.md.")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, metavar="DIR", help=f"output folder (default: {DEFAULT_OUT})")
    p.add_argument("--path", action="append", choices=list(PATHS), dest="paths",
                   help="only this path (repeatable; default: all)")
    p.add_argument("--format", default="png", choices=list(FORMATS), help="figure format (default: png)")
    p.add_argument("--dpi", type=_dpi, default=DEFAULT_DPI, metavar="N", help=f"PNG resolution (default: {DEFAULT_DPI})")
    p.add_argument("--workers", type=int, metavar="N",
                   help="processes to run the cases, references and figures on (default: every core; "
                        "1: one after another in this process); the files are the same either way")
    p.add_argument("--benchmark", type=Path, metavar="FILE",
                   help="the benchmark's results.json whose Rover 5 runs the section 'On a real Rover 5' quotes "
                        "(default: docs/benchmark/results.json, the section left out when it is missing)")


def _names(text):
    items = [t.strip() for t in text.split(",")]
    if not all(items):
        raise argparse.ArgumentTypeError(f"{text!r}: an empty name in the comma-separated list")
    if len(set(items)) != len(items):
        raise argparse.ArgumentTypeError(f"{text!r}: names repeat")
    return items


def _add_benchmark_parser(sub):
    from .options import (BENCHMARK_CACHE as DEFAULT_CACHE, BENCHMARK_CONTROLLERS as CONTROLLERS,
                          BENCHMARK_OUT as DEFAULT_OUT, DEFAULT_DPI, FIGURE_FORMATS as FORMATS)
    from .scenarios import SCENARIOS

    p = sub.add_parser("benchmark", help="run every controller over every path and scenario; write BENCHMARK.md",
                       description="Run the controllers (default: the four built here) over paths I-III in every "
                                   "scenario (initial offset, pose noise and bias through a PoseSensor, actuator "
                                   "mismatch, tight wheel limits, 5 and 20 ms control steps, and nominal), one lap "
                                   "each, in parallel; measure settled error, time into a 1 cm tube, effort and "
                                   "saturation at every step; write a ranking per scenario, figures, results.json "
                                   "and BENCHMARK.md. Finished runs are cached: a rerun recomputes nothing, and "
                                   "gives the same files byte for byte.",
                       epilog="scenarios: " + "; ".join(f"{s.name}: {s.what}" for s in SCENARIOS))
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, metavar="DIR",
                   help=f"BENCHMARK.md, results.json and figures/ (default: {DEFAULT_OUT}); created if missing, with "
                        "its parents")
    p.add_argument("--cache", type=Path, default=DEFAULT_CACHE, metavar="DIR",
                   help=f"the runs' sweep folder, summary.csv and cache/ (default: {DEFAULT_CACHE}); created if "
                        "missing, with its parents")
    p.add_argument("--scenario", type=_names, metavar="NAME,...",
                   help="only these scenarios (default: all): " + ", ".join(s.name for s in SCENARIOS))
    p.add_argument("--controller", type=_names, metavar="NAME|FILE.fmu,...",
                   help=f"only these controllers, or your own FMUs with the controller contract (default: "
                        f"{', '.join(CONTROLLERS)})")
    p.add_argument("--path", type=_paths, metavar="I,II,III,FILE.csv",
                   help="only these paths, and FILE.csv path tables with the columns time,x_d,y_d (default: I, II, III)")
    p.add_argument("--stop-time", type=_seconds, metavar="T",
                   help="stop every run at T s instead of after one lap (the report then says so)")
    p.add_argument("--workers", type=int, metavar="N",
                   help="local worker processes, or LocalCluster workers with --dask local (default: every core)")
    p.add_argument("--dask", metavar="ADDRESS",
                   help="run on the Dask scheduler at ADDRESS (e.g. tcp://host:8786), or 'local' for a "
                        "LocalCluster; needs pip install 'rover-cosim[distributed]'")
    p.add_argument("--timeout", type=_seconds, metavar="SECONDS",
                   help="per run: a run that has taken this long (wall clock) counts as failed")
    p.add_argument("--format", default="png", choices=list(FORMATS), help="figure format (default: png)")
    p.add_argument("--dpi", type=_dpi, default=DEFAULT_DPI, metavar="N", help=f"PNG resolution (default: {DEFAULT_DPI})")


def _cmd_build(args):
    from .build_command import build

    for path in build(args.script, args.out, fmi=args.fmi, log=_say):
        print(path)
    return EXIT_OK


def _config_from(args):
    from .scenario import RunConfig, parse_set

    sets = {}
    for text in args.set:
        inst, param, value = parse_set(text)
        sets[f"{inst}.{param}"] = value
    return RunConfig(path=args.path, time_scale=args.time_scale, stop_time=args.stop_time,
                     step=0.001 if args.step is None else args.step,
                     output_interval=args.output_interval, guidance=args.guidance, algorithm=args.algorithm,
                     start=args.start, sets=sets, plant=args.plant, controller=args.controller)


def _say(text):
    """A note or a log line on stderr."""
    print(text, file=sys.stderr)


def _note(text):
    """A note of rover_cosim.run_notes on stderr (None: nothing to say)."""
    if text is not None:
        _say(text)


def _check_workers(args):
    """--workers of report, benchmark and sweep: a whole number >= 1 (checked before anything runs)."""
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"rover-cosim {args.command}: --workers {args.workers} is out of range: must be an integer "
                         f">= 1")


def _exit_status(outcome):
    """The exit status of a run (a rover_cosim.run_command.RunOutcome): 1 failed, 128 + the signal that stopped it."""
    from .signals import exit_status

    failure = outcome.failure
    if failure is None:
        return EXIT_OK
    signum = getattr(failure, "stop_signal", None)
    return exit_status(signum) if failure.result.status == "interrupted" and signum else \
        EXIT_INTERRUPTED if failure.result.status == "interrupted" else EXIT_FAILED


def _written(args):
    """on_outcome of rover_cosim.run_command: the run's files are in place (see _kept_note)."""
    def written(outcome):
        args.results_written = True
    return written


def _report_outcome(args, outcome, code):
    """Say where the results are and how the run ended."""
    from .results import sidecar_path

    result, written = outcome.result, outcome.written
    if written is not None:
        print(f"results           {written} ({result.rows} rows), metadata {sidecar_path(written)}")
        if written != args.out:
            print(f"note: {args.out} is left as it was (an earlier result, not an unfinished run's): an unfinished "
                  f"run never replaces it; this run's rows and sidecar are {written} and {sidecar_path(written)}",
                  file=sys.stderr)
    if code != EXIT_OK:
        if written is not None and result.rows and result.last_row:
            kept = f"; {result.rows} rows up to t = {result.last_row[0]:.6g} s kept in {written}"
        elif args.out is not None and written is None:
            kept = f"; no rows were written, and {args.out} and {sidecar_path(args.out)} are left as they were"
        else:
            kept = ""
        print(f"rover-cosim: simulation {result.status}: {result.reason}{kept}", file=sys.stderr)


def _cmd_run(args):
    if args.system is not None:
        return _cmd_run_system(args)
    from .run_command import run_config
    from .run_notes import note_saturation, summary

    case, outcome = run_config(_config_from(args), out=args.out, timeout=args.timeout, progress=True,
                               stop_signals=_STOP.get("signals"), log=_say, on_outcome=_written(args))
    code = _exit_status(outcome)
    print(summary(case, outcome.metrics, outcome.result))
    _note(note_saturation(case, outcome.metrics))
    _report_outcome(args, outcome, code)
    return code


#: Options that --system replaces, with their defaults.
_SYSTEM_REPLACES = {"path": "I", "time_scale": "auto", "guidance": "tracking", "start": "reference",
                    "plant": None, "controller": None}


def _cmd_run_system(args):
    from .run_command import run_ssp
    from .run_notes import system_summary
    from .scenario import parse_sets

    given = [f"--{k.replace('_', '-')}" for k, d in _SYSTEM_REPLACES.items() if getattr(args, k) != d]
    if given:
        raise UsageError(f"rover-cosim run: {', '.join(given)} cannot be combined with --system "
                         f"(the SSP file defines the FMUs and their parameters)")
    outcome = run_ssp(args.system, out=args.out, step=args.step, stop_time=args.stop_time,
                      output_interval=args.output_interval, algorithm=args.algorithm, sets=parse_sets(args.set),
                      timeout=args.timeout, progress=True, stop_signals=_STOP.get("signals"), log=_say,
                      on_outcome=_written(args))
    code = _exit_status(outcome)
    print(system_summary(args.system, args.algorithm, outcome.metadata, outcome.result, outcome.metrics))
    _report_outcome(args, outcome, code)
    return code


def _cmd_export(args):
    from .export import export_case

    if args.algorithm is None:
        args.algorithm = "jacobi"
    path, case = export_case(_config_from(args), args.format, args.out, trajectory_fmu=args.trajectory, log=_say)
    print(f"wrote {path}")
    print(f"path {case.config.path}, time scale {case.time_scale:g}, start {case.config.start}, "
          f"h = {case.config.step:g} s, stop time {case.stop_time:.9g} s; instances trajectory, controller, plant")
    print("libcosim's fixedStep algorithm is Jacobi: compare with `rover-cosim run --algorithm jacobi` "
          "and the same options" + ("" if args.format == "osp" else f", or `rover-cosim run --system {path}`"))
    return EXIT_OK


def _cmd_check(args):
    from .contract import check_fmu, report_lines

    result = check_fmu(args.fmu, args.role, log=_say)
    print("\n".join(report_lines(args.fmu, result)))
    return EXIT_OK if result.conforms else EXIT_FAILED


def _cmd_plot(args):
    from .plots import PlotError, plot_file

    try:
        for path in plot_file(args.results, args.out, fmt=args.format, path=args.path, dpi=args.dpi, log=_say):
            print(path)
    except PlotError as exc:
        raise UsageError(str(exc)) from None
    return EXIT_OK


def _cmd_animate(args):
    from .animate import animate_file
    from .plots import PlotError

    try:
        out, frames = animate_file(args.results, args.out, frames=args.frames, fps=args.fps, dpi=args.dpi)
    except PlotError as exc:   # an AnimationError too
        raise UsageError(str(exc)) from None
    print(f"{out} ({frames} frames, {frames / args.fps:.1f} s at {args.fps} frames per second)")
    return EXIT_OK


def _cmd_report(args):
    from .report import make_report

    _check_workers(args)
    print(make_report(args.out, paths=args.paths, fmt=args.format, dpi=args.dpi, workers=args.workers,
                      benchmark=args.benchmark, log=_say))
    return EXIT_OK


def _cmd_benchmark(args):
    from .benchmark import REPORT_NAME, make_benchmark
    from .sweep import SweepInterrupted

    _check_workers(args)
    try:
        report, results = make_benchmark(args.out, args.cache, paths=args.path, scenarios=args.scenario,
                                         controllers=args.controller, stop_time=args.stop_time, workers=args.workers,
                                         dask=args.dask, timeout=args.timeout, fmt=args.format, dpi=args.dpi,
                                         stop_signals=_STOP.get("signals"), log=_say)
    except SweepInterrupted as exc:
        from .signals import exit_status

        print(f"rover-cosim: {exc}; {args.out}/ was not written", file=sys.stderr)
        return exit_status(exc.signum)
    for name, ranks in results["rankings"].items():
        order = ", ".join(r["controller"] for r in ranks)
        print(f"{name:<9} {order}")
    failed = [c for c in results["cases"] if c["status"] != "complete"]
    if failed:
        print(f"note: {len(failed)} of {len(results['cases'])} runs failed; {REPORT_NAME} lists them with the "
              f"reasons", file=sys.stderr)
    print(report)
    return EXIT_OK


def _cmd_sweep(args):
    from .sweep import SweepInterrupted, best_lines, parse_grid, sweep_grid

    _check_workers(args)
    grid = {}
    for text in args.grid:
        key, values = parse_grid(text)
        if key in grid:
            raise UsageError(f"rover-cosim sweep: --grid {key} is given twice; give all its values in one --grid")
        grid[key] = values
    try:
        outcome = sweep_grid(_config_from(args), args.path, grid, args.out, workers=args.workers, dask=args.dask,
                             keep_results=args.keep_results, timeout=args.timeout, max_cases=args.max_cases,
                             plots=not args.no_plots, stop_signals=_STOP.get("signals"), log=_say,
                             announce=sys.stderr.isatty())   # chatter for people; a script sees only the outcome
        result, pngs, code = outcome.summary, outcome.plots, EXIT_OK
    except SweepInterrupted as exc:
        from .signals import exit_status

        result, pngs = exc.summary, []
        print(f"rover-cosim: {exc}", file=sys.stderr)
        code = exit_status(exc.signum)
    print(f"{len(result.rows)} case{'s' if len(result.rows) != 1 else ''}: {result.computed} run, {result.cached} from the cache, "
          f"{len(result.failed)} failed")
    for line in best_lines(result.rows, grid):
        print(line)
    print(f"summary           {result.path}")
    for png in pngs:
        print(f"plot              {png}")
    if code == EXIT_OK and result.failed:
        print(f"rover-cosim: {len(result.failed)} of {len(result.rows)} cases failed; the reasons are in the "
              f"status and reason columns of {result.path}", file=sys.stderr)
        code = EXIT_FAILED
    return code


COMMANDS = {"build": _cmd_build, "run": _cmd_run, "export": _cmd_export, "check": _cmd_check, "plot": _cmd_plot,
            "animate": _cmd_animate, "report": _cmd_report, "sweep": _cmd_sweep, "benchmark": _cmd_benchmark}


def _dispatch(args):
    """Run the command with its signal handling.

    Every command watches SIGINT, SIGTERM and SIGHUP (rover_cosim.signals) from
    the start, whatever this process inherited (a parent that ignores SIGINT
    must not make Ctrl-C do nothing).  The first signal stops the command where
    it is, at any stage (planning, building FMUs, unpacking, connecting,
    drawing), as rover_cosim.signals.Interrupted; the parts that supervise
    simulation processes only record it and stop those processes themselves.
    """
    import threading

    from .signals import Interrupted, StopSignals, active

    if threading.current_thread() is not threading.main_thread():
        return COMMANDS[args.command](args)
    before = active()   # entry()'s record-only watch, which saw the start of the process
    with StopSignals(raising=True) as stop:
        _STOP["signals"] = stop
        try:
            if before is not None and before.requested:   # stopped before the command began
                raise Interrupted(before.first)
            return COMMANDS[args.command](args)
        except Exception:
            # a stop raised inside code it then made fail (an FMU's Python, raising out of fmi2Instantiate,
            # comes back as "cannot instantiate"): the stop is what happened
            if stop.requested:
                raise Interrupted(stop.first) from None
            raise
        finally:
            _STOP.pop("signals", None)


#: Commands that draw figures with matplotlib (sweep unless --no-plots).
_DRAWING = ("plot", "report", "benchmark", "sweep")


def _note_matplotlib_config(args):
    """One line, instead of matplotlib's two warnings, when $MPLCONFIGDIR is not a writable folder."""
    if args.command not in _DRAWING or getattr(args, "no_plots", False):
        return
    logging.getLogger("matplotlib").setLevel(logging.ERROR)
    folder = os.environ.get("MPLCONFIGDIR")
    if folder and not (os.path.isdir(folder) and os.access(folder, os.W_OK | os.X_OK)):
        print(f"note: MPLCONFIGDIR {folder} is not a writable folder; matplotlib keeps its cache in a temporary "
              f"one (its start is slower)", file=sys.stderr)


def main(argv=None):
    """Run the command line; return the exit status (see the module docstring).

    When the reader of stdout has gone (``rover-cosim run | head -1``), the command
    still finishes its files, prints nothing more, and ends with 141 (128 +
    SIGPIPE) where it would have ended with 0, as a Unix tool does
    (:class:`rover_cosim.outputs.ClosedPipeGuard`).
    """
    import signal

    from .outputs import ClosedPipeGuard, names_as_their_bytes

    default_hook = sys.unraisablehook
    sys.unraisablehook = _quiet_stop_in_finalizer(default_hook)
    try:
        with ClosedPipeGuard() as guard, names_as_their_bytes():
            code = _main(argv)
    finally:
        sys.unraisablehook = default_hook
    return 128 + signal.SIGPIPE if guard.stdout_closed and code == EXIT_OK else code


def _quiet_stop_in_finalizer(default):
    """An unraisable-exception hook that says nothing of a stop signal raised inside a finalizer.

    A stop is raised where Python is (rover_cosim.signals), and that can be a ``__del__``
    (a ZipFile's), where Python can only print it as "Exception ignored" with a traceback.
    The stop itself is recorded, and the command's stop checks act on it.
    """
    def hook(unraisable):
        if isinstance(unraisable.exc_value, KeyboardInterrupt):
            return
        default(unraisable)
    return hook


def _kept_note(args):
    """What an interrupted ``run --out FILE`` left: nothing written, FILE and its sidecar as they were."""
    from .results import sidecar_path

    out = getattr(args, "out", None) if args is not None and getattr(args, "command", None) == "run" else None
    if out is None or getattr(args, "results_written", False):
        return ""
    return f"; no rows were written, and {out} and {sidecar_path(out)} are left as they were"


def _main(argv=None):
    from rover_cosim_build.build_fmus import BuildError

    from .errors import (ConfigError, FMUError, OutputPathError, OutputWriteError, SimulationError, StepFailed,
                         UnsafeTempDir)
    from .signals import exit_status

    parser = build_parser()
    args = None
    try:
        args = parser.parse_args(argv)
        logging.basicConfig(level=logging.DEBUG if args.verbose else logging.WARNING,
                            format="%(levelname)s %(name)s: %(message)s")
        if not args.verbose:  # FMU messages reach the user through the one-line error
            logging.getLogger("rover_cosim.fmu").setLevel(logging.CRITICAL + 1)
            _note_matplotlib_config(args)
        if args.command is None:
            parser.print_help()
            return EXIT_USAGE
        if getattr(args, "unpack_limit", None) is not None:
            from .archive import set_unpack_limit
            set_unpack_limit(args.unpack_limit)   # for this process and the ones it starts
        return _dispatch(args)
    except (UsageError, ConfigError, FMUError, OutputPathError, UnsafeTempDir) as exc:
        print(f"rover-cosim: {exc}" if not str(exc).startswith("rover-cosim") else str(exc), file=sys.stderr)
        return EXIT_USAGE
    except StepFailed as exc:  # during initialization: the FMU rejected a parameter
        print(f"rover-cosim: {exc}", file=sys.stderr)
        return EXIT_USAGE if exc.function == "initialization" else EXIT_FAILED
    except (BuildError, OutputWriteError) as exc:
        print(f"rover-cosim: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except SimulationError as exc:
        print(f"rover-cosim: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt as exc:   # rover_cosim.signals.Interrupted, or a Ctrl-C raised by Python
        from .signals import describe
        signum = getattr(exc, "signum", None)
        print(f"rover-cosim: interrupted ({describe(signum) if signum else 'Ctrl-C'}){_kept_note(args)}",
              file=sys.stderr)
        return exit_status(signum) if signum else EXIT_INTERRUPTED
    except OSError as exc:
        what = exc.strerror or str(exc) or type(exc).__name__
        print(f"rover-cosim: {what}: {exc.filename or ''}".rstrip(": "), file=sys.stderr)
        return EXIT_FAILED


def entry():
    """Console-script entry point: the exit status is the one main() decided.

    Results and messages are flushed first; then the process ends without the
    interpreter's teardown, where pythonfmu's embedded modules have been seen to
    corrupt the heap (a crash there would turn a success into a failure).

    The process adopts the orphans of the processes it starts (FMU code may
    leave daemons, a killed compiler its passes) and, at the end, kills
    whatever is left below it.
    """
    import signal

    from .signals import STOP_SIGNALS, StopSignals, adopt_orphans

    adopt_orphans()
    # Signals are recorded, never raised, around the command's own watch (_dispatch), for the life of the
    # process (it ends in os._exit below): one that arrives once the outcome is decided (a Ctrl-C repeated
    # after the run has been stopped and reported) changes nothing; one before the watch begins stops it.
    StopSignals().__enter__()
    code = main()
    for s in STOP_SIGNALS:   # the outcome is decided: a late signal changes nothing
        signal.signal(s, signal.SIG_IGN)
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    except (OSError, ValueError):
        pass
    finally:
        _leave_no_process()
        os._exit(code)


def _leave_no_process():
    """Kill every process this one started that is still there (FMU code's, a compiler's, Dask's), and adopted."""
    try:
        from .signals import helpers, is_subreaper, kill_descendants
        if is_subreaper():
            kill_descendants(keep=helpers(), reap=False)
    except Exception:   # pragma: no cover - /proc unreadable: nothing more can be done
        pass


if __name__ == "__main__":
    entry()
