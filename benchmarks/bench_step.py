"""Cost per communication step of the Figure 3 loop, and memory of long runs.

Prints one table.  Every loop runs the same built FMUs (path I, tracking
guidance, reference start, h = 1 ms) and reports the median over interleaved
repetitions (in a rotating order), so that drift on a shared machine hits all
loops alike.  Quote
ratios from one run, not absolute times.

    python benchmarks/bench_step.py [--steps N] [--repeat R] [--memory-steps M]
    python benchmarks/bench_step.py --floor      # one line, a few seconds: this machine's calibration figure
    python benchmarks/bench_step.py --fmi3       # floor and master of FMI 2.0 and FMI 3.0 only, interleaved

``--floor`` prints only the floor (below), wall and CPU, with the load average:
the docs quote every time beside the floor measured with it, so that a reader can
scale a time to their own machine by the ratio of the two floors.

Rows:
  floor       the bare FMI calls one closed-loop step needs, from a tight loop with
              precomputed ctypes arrays: controller set 9, doStep, get 2;
              plant set 2, doStep, get 3 (no trajectory, no recording)
  bodies      the slave classes' do_step, in-process, without FMI
  master      a whole rover-cosim run (trajectory, metrics, recording every 100
              steps), start-up excluded
  unchecked   the same without the per-step check for NaN and inf (Master.check_finite
              off), to measure what that check costs
  libcosim    libcosimpy (OSP's C++ Jacobi master) stepping the same system:
              the OSP export with TrajectorySource.fmu when this checkout has it,
              otherwise plant + controller with a constant reference
  fmpy.ssp    fmpy.ssp.simulate_ssp on the SSP export, when this checkout has it
  supervised  the master in a supervised child process, rows streamed to a CSV, as
              `rover-cosim run --out` does it (stepping only)
  floor3, master3   floor and master with the FMI 3.0 editions of the same FMUs
              (`rover-cosim build --fmi 3`; fmi3SetFloat64, fmi3DoStep, fmi3GetFloat64),
              when pythonfmu3 is installed

With --fmi3 only floor, master, floor3 and master3 run, and the table adds the
CPU seconds per step of each loop, the load average before and after, and the
ratios FMI 3.0 / FMI 2.0 from that one run.

A second table gives the cost of supervision per run: the whole call of an
in-process run against a supervised one (start the child, load the FMUs, step,
stream, clean up), and a third the peak memory: in one process with the rows in
memory, and for `rover-cosim run --out`, whose rows go to disk as they come.
"""
import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rover_cosim.scenario import RunConfig, ensure_fmus, prepare, run_case

from ending import end   # benchmarks/ending.py, beside this script

H = 1e-3


def _case(fmus, steps, output_every=100):
    return prepare(RunConfig(path="I", stop_time=steps * H, step=H, output_interval=output_every * H,
                             plant=fmus["RoverPlant"], controller=fmus["IntegralController"]))


def bench_master(fmus, steps):
    result, _, _ = run_case(_case(fmus, steps))
    return result.wall_time / result.steps


def bench_unchecked(fmus, steps):
    from rover_cosim.master import Master

    Master.check_finite = False
    try:
        return bench_master(fmus, steps)
    finally:
        Master.check_finite = True


def bench_supervised(fmus, steps):
    from rover_cosim.supervise import CaseJob, run_supervised

    with tempfile.TemporaryDirectory() as tmp:
        result, _, _ = run_supervised(CaseJob(_case(fmus, steps)), csv_path=Path(tmp) / "r.csv")
    return result.wall_time / result.steps


def supervision_cost(fmus, steps, repeat):
    """Median seconds of a whole run call, in-process and supervised (with its CSV)."""
    from rover_cosim.supervise import CaseJob, run_supervised

    inproc, supervised = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(repeat):
            case = _case(fmus, steps)
            t = time.perf_counter()
            run_case(case)
            inproc.append(time.perf_counter() - t)
            t = time.perf_counter()
            run_supervised(CaseJob(case), csv_path=Path(tmp) / "r.csv")
            supervised.append(time.perf_counter() - t)
    return statistics.median(inproc), statistics.median(supervised)


_CLI_MEMORY = """
import resource, subprocess, sys
subprocess.run([sys.executable, "-m", "rover_cosim.cli", "run", "--path", "I", "--stop-time", sys.argv[1],
                "--output-interval", sys.argv[2], "--plant", sys.argv[3], "--controller", sys.argv[4],
                "--out", sys.argv[5]], check=True, capture_output=True)
# the largest of the CLI and its simulation child (waited for by the CLI)
print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024)
"""


def cli_memory(fmus, steps, every, workdir):
    out = Path(workdir) / "memory.csv"
    proc = subprocess.run([sys.executable, "-c", _CLI_MEMORY, repr(steps * H), repr(every * H),
                           str(fmus["RoverPlant"]), str(fmus["IntegralController"]), str(out)],
                          capture_output=True, text=True, check=True)
    rows = sum(1 for _ in open(out)) - 1
    out.unlink()
    return {"rss_mib": float(proc.stdout.strip()), "rows": rows}


def bench_floor(fmus, steps):
    """Bare FMI calls, with the controller fed a realistic constant state."""
    from rover_cosim.components import FMUComponent

    case = _case(fmus, steps)
    plant = FMUComponent("plant", fmus["RoverPlant"]).instantiate()
    ctrl = FMUComponent("controller", fmus["IntegralController"]).instantiate()
    try:
        plant.set_parameters(case.overrides["plant"])
        ctrl.set_parameters(case.overrides["controller"])
        plant.initialize(0.0)
        ctrl.initialize(0.0)
        c_in, c_out = ctrl.bind(ctrl.inputs, ["v_L_cmd", "v_R_cmd"])
        p_in, p_out = plant.bind(["v_L_cmd", "v_R_cmd"], ["x", "y", "theta"])
        c_in[:] = list(case.trajectory.evaluate(0.0)) + list(case.trajectory.pose(0.0))
        cs, cd, cg, cc = ctrl._set_real, ctrl._do_step, ctrl._get_real, ctrl._c
        ps, pd, pg, pc = plant._set_real, plant._do_step, plant._get_real, plant._c
        civr, covr, pivr, povr = ctrl._in_vr, ctrl._out_vr, plant._in_vr, plant._out_vr
        status = 0
        started, cpu = time.perf_counter(), time.process_time()
        for k in range(steps):
            t = k * H
            status |= cs(cc, civr, 9, c_in)
            status |= cd(cc, t, H, 1)
            status |= cg(cc, covr, 2, c_out)
            status |= ps(pc, pivr, 2, p_in)
            status |= pd(pc, t, H, 1)
            status |= pg(pc, povr, 3, p_out)
        elapsed, cpu = time.perf_counter() - started, time.process_time() - cpu
        if status > 1:
            raise RuntimeError(f"floor loop: an FMI call failed (status bits {status})")
        bench_floor.cpu = cpu / steps
        return elapsed / steps
    finally:
        ctrl.close()
        plant.close()


def bench_floor3(fmus, steps):
    """The floor with the FMI 3.0 FMUs: the same calls, FMI 3.0's (value counts, doStep's flags)."""
    import ctypes

    from rover_cosim.components import fmu_component

    case = _case(fmus, steps)
    plant = fmu_component("plant", fmus["RoverPlant"]).instantiate()
    ctrl = fmu_component("controller", fmus["IntegralController"]).instantiate()
    try:
        plant.set_parameters(case.overrides["plant"])
        ctrl.set_parameters(case.overrides["controller"])
        plant.initialize(0.0)
        ctrl.initialize(0.0)
        c_in, c_out = ctrl.bind(ctrl.inputs, ["v_L_cmd", "v_R_cmd"])
        p_in, p_out = plant.bind(["v_L_cmd", "v_R_cmd"], ["x", "y", "theta"])
        c_in[:] = list(case.trajectory.evaluate(0.0)) + list(case.trajectory.pose(0.0))
        cs, cd, cg, cc = ctrl._set_real, ctrl._do_step, ctrl._get_real, ctrl._c
        ps, pd, pg, pc = plant._set_real, plant._do_step, plant._get_real, plant._c
        civr, covr, pivr, povr = ctrl._in_vr, ctrl._out_vr, plant._in_vr, plant._out_vr
        flags = [ctypes.byref(ctypes.c_bool()) for _ in range(3)]
        last = ctypes.byref(ctypes.c_double())
        status = 0
        started, cpu = time.perf_counter(), time.process_time()
        for k in range(steps):
            t = k * H
            status |= cs(cc, civr, 9, c_in, 9)
            status |= cd(cc, t, H, True, *flags, last)
            status |= cg(cc, covr, 2, c_out, 2)
            status |= ps(pc, pivr, 2, p_in, 2)
            status |= pd(pc, t, H, True, *flags, last)
            status |= pg(pc, povr, 3, p_out, 3)
        elapsed, cpu = time.perf_counter() - started, time.process_time() - cpu
        if status > 1:
            raise RuntimeError(f"FMI 3.0 floor loop: an FMI call failed (status bits {status})")
        bench_floor3.cpu = cpu / steps
        return elapsed / steps
    finally:
        ctrl.close()
        plant.close()


def _fmi3_fmus(folder):
    """rover-cosim's FMI 3.0 plant and controller built into ``folder``, or None without pythonfmu3."""
    try:
        from rover_cosim_build import fmi3

        paths = fmi3.build(Path(folder), ["RoverPlant", "IntegralController"])
    except Exception:   # pythonfmu3 missing (BuildError), or no build at all in this checkout
        return None
    return {path.stem: path for path in paths}


def bench_fmi3(fmus, fmus3, steps, repeat):
    """floor, master, floor3, master3 interleaved; print their table with CPU seconds and the load average."""
    loops = {"floor": lambda: bench_floor(fmus, steps), "master": lambda: bench_master(fmus, steps),
             "floor3": lambda: bench_floor3(fmus3, steps), "master3": lambda: bench_master(fmus3, steps)}
    times, cpus = {name: [] for name in loops}, {name: [] for name in loops}
    load_before, cpu_started, wall_started = os.getloadavg(), time.process_time(), time.perf_counter()
    order = list(loops)
    for rep in range(repeat):
        for name in order[rep % len(order):] + order[:rep % len(order)]:
            cpu = time.process_time()
            times[name].append(loops[name]())
            # the floors time their loop alone; the masters' CPU includes their start-up (a few ms)
            cpus[name].append(getattr(bench_floor if name == "floor" else bench_floor3, "cpu")
                              if name.startswith("floor") else (time.process_time() - cpu) / steps)
    load_after = os.getloadavg()
    med = {k: statistics.median(v) for k, v in times.items()}
    cpu = {k: statistics.median(v) for k, v in cpus.items()}
    print(f"# FMI 3.0 against FMI 2.0, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}: {platform.node()}, "
          f"{os.cpu_count()} cores, Python {platform.python_version()}; {steps} steps x {repeat} interleaved "
          f"repetitions, medians")
    print(f"# load average {', '.join(f'{v:.2f}' for v in load_before)} before, "
          f"{', '.join(f'{v:.2f}' for v in load_after)} after; {time.process_time() - cpu_started:.1f} s CPU in "
          f"{time.perf_counter() - wall_started:.1f} s wall")
    print()
    print("| loop | us per step | us CPU per step | x FMI 2.0 floor | FMI 3.0 / FMI 2.0, wall "
          "| FMI 3.0 / FMI 2.0, CPU |")
    print("| --- | ---: | ---: | ---: | ---: | ---: |")
    for name in order:
        ratios = (f"{med[name] / med[name[:-1]]:.2f} | {cpu[name] / cpu[name[:-1]]:.2f}" if name.endswith("3")
                  else " | ")
        print(f"| {name} | {1e6 * med[name]:.1f} | {1e6 * cpu[name]:.1f} | {med[name] / med['floor']:.2f} "
              f"| {ratios} |")


def bench_bodies(fmus, steps):
    from rover_fmu_src.integral_controller import IntegralController
    from rover_fmu_src.rover_plant import RoverPlant

    case = _case(fmus, steps)
    plant, ctrl = RoverPlant(instance_name="plant"), IntegralController(instance_name="controller")
    for slave, inst in ((plant, "plant"), (ctrl, "controller")):
        for k, v in case.overrides[inst].items():
            setattr(slave, k, v)
        slave.setup_experiment(0.0)
        slave.enter_initialization_mode()
        slave.exit_initialization_mode()
    (ctrl.x_d, ctrl.y_d, ctrl.xdot_d, ctrl.ydot_d, ctrl.xddot_d, ctrl.yddot_d) = case.trajectory.evaluate(0.0)
    ctrl.x, ctrl.y, ctrl.theta = case.trajectory.pose(0.0)
    started = time.perf_counter()
    for k in range(steps):
        t = k * H
        ctrl.do_step(t, H)
        plant.do_step(t, H)
    return (time.perf_counter() - started) / steps


def _osp_export(fmus, steps, out):
    """The OSP export of the benchmark case, if this checkout has the export; else None."""
    try:
        from rover_cosim import export  # noqa: F401  (the interoperability issue)
    except ImportError:
        return None
    proc = subprocess.run([sys.executable, "-m", "rover_cosim.cli", "export", "--format", "osp", "--out", str(out),
                           "--path", "I", "--stop-time", str(steps * H), "--step", str(H)],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        return None
    return out / "OspSystemStructure.xml"


def bench_libcosim(fmus, steps, workdir):
    try:
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimSlave import CosimLocalSlave
    except ImportError:
        return None, "libcosimpy not installed"
    log_output_level(CosimLogLevel.ERROR)
    h_ns = int(round(H * 1e9))
    osp = _osp_export(fmus, steps, Path(workdir) / "osp")
    if osp is not None:
        execution = CosimExecution.from_osp_config_file(str(osp.parent))
        what = "OSP export, 3 FMUs"
    else:
        case = _case(fmus, steps)
        execution = CosimExecution.from_step_size(h_ns)
        idx = {}
        for inst, name in (("plant", "RoverPlant"), ("controller", "IntegralController")):
            idx[inst] = execution.add_local_slave(CosimLocalSlave(fmu_path=str(fmus[name]), instance_name=inst))
        vr = {inst: {v.name.decode(): v.reference for v in execution.slave_variables(i)} for inst, i in idx.items()}
        for inst in idx:
            for k, v in case.overrides[inst].items():
                if isinstance(v, int) and not isinstance(v, bool):
                    execution.integer_initial_value(idx[inst], vr[inst][k], v)
                else:
                    execution.real_initial_value(idx[inst], vr[inst][k], float(v))
        ref = dict(zip(["x_d", "y_d", "xdot_d", "ydot_d", "xddot_d", "yddot_d"], case.trajectory.evaluate(0.0)))
        for k, v in ref.items():
            execution.real_initial_value(idx["controller"], vr["controller"][k], v)
        for a, b in (("plant.x", "controller.x"), ("plant.y", "controller.y"), ("plant.theta", "controller.theta"),
                     ("controller.v_L_cmd", "plant.v_L_cmd"), ("controller.v_R_cmd", "plant.v_R_cmd")):
            (si, sp), (di, dp) = a.split("."), b.split(".")
            execution.connect_real_variables(idx[si], vr[si][sp], idx[di], vr[di][dp])
        what = "plant + controller, constant reference"
    execution.step(1)  # initialization happens on the first step; time the rest
    started = time.perf_counter()
    execution.step(steps - 1)
    elapsed = time.perf_counter() - started
    del execution
    return elapsed / (steps - 1), what


def bench_fmpy_ssp(fmus, steps, workdir):
    try:
        from rover_cosim import export  # noqa: F401
        from fmpy.ssp.simulation import simulate_ssp
    except ImportError:
        return None, "no SSP export in this checkout"
    ssp = Path(workdir) / "system.ssp"
    proc = subprocess.run([sys.executable, "-m", "rover_cosim.cli", "export", "--format", "ssp", "--out", str(ssp),
                           "--path", "I", "--stop-time", str(steps * H), "--step", str(H)],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        return None, f"export failed: {proc.stderr.strip()}"
    started = time.perf_counter()
    simulate_ssp(str(ssp), stop_time=steps * H, step_size=H)
    return (time.perf_counter() - started) / steps, "SSP export, 3 FMUs (includes start-up)"


_MEMORY_CHILD = """
import json, resource, sys
from rover_cosim.scenario import RunConfig, prepare, run_case
steps, every, plant, ctrl = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3], sys.argv[4]
case = prepare(RunConfig(path="I", stop_time=steps * 1e-3, step=1e-3, output_interval=every * 1e-3,
                         plant=plant, controller=ctrl))
result, _, _ = run_case(case)
print(json.dumps({"rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, "rows": len(result.data),
                  "us_per_step": 1e6 * result.wall_time / result.steps}))
"""


def memory(fmus, steps, every):
    proc = subprocess.run([sys.executable, "-c", _MEMORY_CHILD, str(steps), str(every),
                           str(fmus["RoverPlant"]), str(fmus["IntegralController"])],
                          capture_output=True, text=True, check=True)
    return json.loads(proc.stdout)


def _in_child(name, fmus, steps, workdir):
    """Run bench_<name> in a fresh process: libcosim's worker threads and fmpy.ssp's
    loaded FMUs must not linger in the process that times the other loops."""
    proc = subprocess.run([sys.executable, __file__, "--child", name, str(Path(fmus["RoverPlant"]).parent),
                           str(steps), str(workdir)], capture_output=True, text=True)
    if proc.returncode != 0:
        return None, f"failed: {proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else proc.returncode}"
    t, note = json.loads(proc.stdout.strip().splitlines()[-1])
    return t, note


def _child(name, fmu_dir, steps, workdir):
    fmus = {n: Path(fmu_dir) / f"{n}.fmu" for n in ("RoverPlant", "IntegralController")}
    fn = {"libcosim": bench_libcosim, "fmpy.ssp": bench_fmpy_ssp}[name]
    sub = Path(workdir) / f"{name}-{os.getpid()}"
    sub.mkdir()
    print(json.dumps(fn(fmus, int(steps), sub)))


def print_floor(fmus, steps, repeat):
    """One line: the floor's median over ``repeat`` loops, wall and CPU per step, and the load average."""
    walls, cpus = [], []
    for _ in range(repeat):
        walls.append(bench_floor(fmus, steps))
        cpus.append(bench_floor.cpu)
    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    print(f"floor {1e6 * statistics.median(walls):.1f} us per step wall, {1e6 * statistics.median(cpus):.1f} us CPU "
          f"(median of {repeat} x {steps} steps; load average {load}; {platform.node()}, {os.cpu_count()} cores)")


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--child"]:
        return _child(*argv[1:])
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000, help="steps per timed loop (default 20000)")
    parser.add_argument("--repeat", type=int, default=5, help="interleaved repetitions (default 5)")
    parser.add_argument("--memory-steps", type=int, default=1_000_000,
                        help="steps of the memory runs (default 1e6; 0 skips them)")
    parser.add_argument("--floor", action="store_true",
                        help="print only the floor, wall and CPU per step, and the load average: the calibration "
                             "figure the docs quote beside their times")
    parser.add_argument("--fmi3", action="store_true",
                        help="only the floor and the master of FMI 2.0 and of FMI 3.0 (needs pythonfmu3), with CPU "
                             "seconds and the load average")
    args = parser.parse_args(argv)

    with tempfile.TemporaryDirectory() as tmp:
        fmus = ensure_fmus(Path(tmp) / "fmus")
        if args.floor:
            return print_floor(fmus, args.steps, args.repeat)
        fmus3 = _fmi3_fmus(Path(tmp) / "fmus3")
        if args.fmi3:
            if fmus3 is None:
                parser.exit(1, "--fmi3 needs the FMI 3.0 build: pip install 'rover-cosim[fmi3]'\n")
            return bench_fmi3(fmus, fmus3, args.steps, args.repeat)
        loops = {"floor": bench_floor, "bodies": bench_bodies, "master": bench_master, "unchecked": bench_unchecked,
                 "supervised": bench_supervised}
        if fmus3 is not None:
            loops["floor3"] = lambda _, steps: bench_floor3(fmus3, steps)
            loops["master3"] = lambda _, steps: bench_master(fmus3, steps)
        times = {name: [] for name in loops}
        times["libcosim"] = []
        notes = {}
        order = list(loops) + ["libcosim"]
        for rep in range(args.repeat):
            # rotate the order, so that no loop always runs right after the same other one
            for name in order[rep % len(order):] + order[:rep % len(order)]:
                if name == "libcosim":
                    t, notes["libcosim"] = _in_child("libcosim", fmus, args.steps, tmp)
                    if t is not None:
                        times["libcosim"].append(t)
                else:
                    times[name].append(loops[name](fmus, args.steps))
        t, notes["fmpy.ssp"] = _in_child("fmpy.ssp", fmus, args.steps, tmp)
        times["fmpy.ssp"] = [t] if t is not None else []
        med = {k: statistics.median(v) for k, v in times.items() if v}

        print(f"# rover-cosim per-step cost, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}")
        print(f"# {platform.node()}: {os.cpu_count()} cores, {platform.processor() or platform.machine()}, "
              f"Python {platform.python_version()}; {args.steps} steps x {args.repeat} repetitions, medians")
        print()
        print("| loop | us per step | x floor | libcosim / this | note |")
        print("| --- | ---: | ---: | ---: | --- |")
        floor, lib = med["floor"], med.get("libcosim")
        if fmus3 is None:
            notes["floor3"] = notes["master3"] = "pythonfmu3 not installed"
        else:
            notes["floor3"] = f"FMI 3.0: {med['floor3'] / floor:.2f} x the FMI 2.0 floor"
            notes["master3"] = f"FMI 3.0: {med['master3'] / med['master']:.2f} x the FMI 2.0 master"
        for name in ("floor", "bodies", "master", "unchecked", "supervised", "floor3", "master3", "libcosim", "fmpy.ssp"):
            if name not in med:
                print(f"| {name} | n/a | | | {notes.get(name, '')} |")
                continue
            ratio_lib = f"{lib / med[name]:.1f}" if lib else ""
            print(f"| {name} | {1e6 * med[name]:.1f} | {med[name] / floor:.2f} | {ratio_lib} | {notes.get(name, '')} |")

        print()
        print(f"The check for NaN and inf after every step: master / unchecked = "
              f"{med['master'] / med['unchecked']:.3f} ({1e6 * (med['master'] - med['unchecked']):+.2f} us per step)")
        print()
        inproc, supervised = supervision_cost(fmus, args.steps, args.repeat)
        print(f"| whole run of {args.steps} steps | s | per run over in-process |")
        print("| --- | ---: | ---: |")
        print(f"| in-process (`run_case`, rows in memory) | {inproc:.3f} | |")
        print(f"| supervised (`rover-cosim run --out`: child process, CSV streamed) | {supervised:.3f} | "
              f"{1e3 * (supervised - inproc):+.0f} ms |")

        if args.memory_steps:
            print()
            print("| run of path I, h = 1 ms | steps | rows | peak RSS (MiB) |")
            print("| --- | ---: | ---: | ---: |")
            for steps, every, label in ((args.memory_steps // 10, 1000, "in one process, output every 1 s"),
                                        (args.memory_steps, 1000, "in one process, output every 1 s"),
                                        (args.memory_steps, 1, "in one process, output every step")):
                m = memory(fmus, steps, every)
                print(f"| {label} | {steps} | {m['rows']} | {m['rss_mib']:.0f} |")
            for steps, every in ((args.memory_steps // 10, 1), (args.memory_steps, 1)):
                m = cli_memory(fmus, steps, every, tmp)
                print(f"| `rover-cosim run --out`, output every step | {steps} | {m['rows']} | {m['rss_mib']:.0f} |")


if __name__ == "__main__":
    main()
    end()   # without the teardown (benchmarks/ending.py)
