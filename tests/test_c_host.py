"""The FMUs outside Python: tiny C hosts (tests/c_host/fmi2_host.c, fmi2_threads.c), compiled with gcc.

The host runs with an empty environment (no LD_PRELOAD, no PYTHONPATH, nothing
else): rover-cosim's loader (build_scripts/python_loader.c), which is each FMU's
Linux binary, finds a libpython for pythonfmu's binary.  Every FMU's results
must equal fmpy's, run in this Python with the same calls.

Also here: the FMUs in a venv of Debian's /usr/bin/python3.11, which has
libpython linked into the executable (the loader must use that one and load no
second libpython), and the one-line message when no Python can be found.

And threads (tests/c_host/fmi2_threads.c): several threads of one C host
load, instantiate, step and free the FMUs at once, different FMUs and the same
FMU twice, with results equal to running the same co-simulations one after
another; and 1000 instantiate/free cycles in one process leave memory bounded.

Skipped, saying why, without gcc (then the FMUs carry no loader).
"""
import json
import math
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from rover_cosim_build import build_fmus

SOURCE = Path(__file__).parent / "c_host" / "fmi2_host.c"
THREADS_SOURCE = Path(__file__).parent / "c_host" / "fmi2_threads.c"
CLEAN_ENV = {}   # not even PATH: nothing from the environment helps the FMU load
DEBIAN_PYTHON = Path("/usr/bin/python3.11")


def compile_host(source, exe):
    """Compile a C host with gcc (skipping the test without it); return the executable."""
    if shutil.which("gcc") is None:
        pytest.skip("gcc is not installed (and the FMUs were built without rover-cosim's loader)")
    subprocess.run(["gcc", "-O1", "-Wall", "-Wextra", "-Werror", "-o", str(exe), str(source), "-ldl", "-lpthread"],
                   check=True, capture_output=True, text=True)
    return exe


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    return compile_host(SOURCE, tmp_path_factory.mktemp("c_host") / "fmi2_host")


def _refs(fmu):
    md = read_model_description(str(fmu))
    return md, {v.name: v.valueReference for v in md.modelVariables}


def run_host(host, fmu, folder, step, n, sets, gets, env=None, extra=(), integers=None):
    """Run the C host on ``fmu`` extracted into ``folder``; return the CompletedProcess.

    ``sets`` are Real inputs or parameters, ``integers`` Integer ones, set in initialization mode.
    """
    md, vr = _refs(fmu)
    unzipped = Path(extract(str(fmu), str(folder)))
    binary = unzipped / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
    items = [f"{vr[k]}={v!r}" for k, v in sets.items()] + [f"i{vr[k]}={v}" for k, v in (integers or {}).items()]
    args = [str(host), str(binary), (unzipped / "resources").as_uri(), md.guid, repr(step), str(n),
            ",".join(items), ",".join(str(vr[k]) for k in gets), *extra]
    return subprocess.run(args, capture_output=True, text=True, env=CLEAN_ENV if env is None else env,
                          timeout=60)


def run_fmpy(fmu, folder, step, n, sets, gets):
    """The same calls as the C host, through fmpy in this process."""
    md, vr = _refs(fmu)
    unzipped = extract(str(fmu), str(folder))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="host")
    slave.instantiate()
    try:
        slave.setupExperiment(startTime=0.0, stopTime=step * n)
        slave.enterInitializationMode()
        if sets:
            slave.setReal([vr[k] for k in sets], list(sets.values()))
        slave.exitInitializationMode()
        for k in range(n):
            slave.doStep(currentCommunicationPoint=k * step, communicationStepSize=step)
        values = slave.getReal([vr[k] for k in gets])
        slave.terminate()
    finally:
        slave.freeInstance()
        slave.freeLibrary()
    return values


def values_of(proc):
    assert proc.returncode == 0, proc.stderr
    return [float(line) for line in proc.stdout.split()]


#: A pose off the reference and a moving reference: every output of the controllers is non-trivial.
CONTROLLER_INPUTS = {"x_d": 0.3, "y_d": 1.9, "xdot_d": -0.05, "ydot_d": 0.22, "xddot_d": -0.01, "yddot_d": -0.002,
                     "x": 0.25, "y": 1.95, "theta": 1.7}


#: Environments the C host runs in: nothing at all, and a PATH whose python3 is another
#: installation than the FMU's libpython (Debian's /usr/bin/python3, with `math` built in).
ENVIRONMENTS = {"empty": {}, "PATH with another python3": {"PATH": "/usr/bin:/bin"}}


#: Each FMU alone: (name, step, steps, values set in initialization mode, outputs read at the end).
SINGLE_CASES = [
    ("RoverPlant", 0.01, 200, {"v_L_cmd": 0.1, "v_R_cmd": 0.2}, ("x", "y", "theta", "v_L", "v_R")),
    ("IntegralController", 0.001, 500, CONTROLLER_INPUTS, ("v_L_cmd", "v_R_cmd", "theta_des", "z1", "z2", "u1")),
    ("KanayamaController", 0.001, 500, CONTROLLER_INPUTS, ("v_L_cmd", "v_R_cmd", "theta_des", "e_x", "e_y")),
    ("PIDController", 0.001, 500, CONTROLLER_INPUTS, ("v_L_cmd", "v_R_cmd", "theta_des", "z1", "z2")),
    ("SlidingModeController", 0.001, 500, CONTROLLER_INPUTS, ("v_L_cmd", "v_R_cmd", "theta_des", "z1", "z2")),
    ("TrajectorySource", 0.001, 1500, {"time_scale": 2.0}, ("x_d", "y_d", "xdot_d", "yddot_d")),
    ("PoseSensor", 0.001, 10, {"x": 0.3, "y": -1.2, "theta": 2.5}, ("x_meas", "y_meas", "theta_meas")),
    ("RoverPlantDynamic", 0.001, 300, {"v_L_cmd": 0.1, "v_R_cmd": 0.2},
     ("x", "y", "theta", "v_L", "v_R", "i_L", "u_R", "phi_L")),
    ("OdometrySensor", 0.001, 30, {"x": 0.3, "y": -1.2, "theta": 2.5, "phi_L": 0.5, "phi_R": 0.7},
     ("x_meas", "y_meas", "theta_meas", "n_L")),
]


@pytest.mark.parametrize("environment", list(ENVIRONMENTS))
@pytest.mark.parametrize("name, step, n, sets, gets", SINGLE_CASES)
def test_every_fmu_runs_in_a_c_host_with_a_clean_environment_as_in_fmpy(host, fmu_dir, tmp_path, name, step, n,
                                                                        sets, gets, environment):
    fmu = fmu_dir / f"{name}.fmu"
    got = values_of(run_host(host, fmu, tmp_path / "c", step, n, sets, gets, env=ENVIRONMENTS[environment]))
    expected = run_fmpy(fmu, tmp_path / "py", step, n, sets, gets)
    assert len(got) == len(gets)
    assert all(math.isclose(g, e, rel_tol=0, abs_tol=1e-12) for g, e in zip(got, expected)), (got, expected)
    assert any(abs(e) > 1e-6 for e in expected)   # the comparison is not of zeros


def test_the_plant_in_the_c_host_drives_the_exact_circle(host, plant_fmu, tmp_path):
    x, y, theta = values_of(run_host(host, plant_fmu, tmp_path, 0.01, 200, {"v_L_cmd": 0.1, "v_R_cmd": 0.2},
                                     ("x", "y", "theta")))
    v, omega, t = 0.15, 0.1 / 0.277, 2.0   # a circle of radius v/omega
    assert math.isclose(x, v / omega * math.sin(omega * t), abs_tol=1e-12)
    assert math.isclose(y, v / omega * (1 - math.cos(omega * t)), abs_tol=1e-12)
    assert math.isclose(theta, omega * t, abs_tol=1e-12)


def test_an_extraction_folder_with_unusual_characters_works(host, plant_fmu, tmp_path):
    """The loader percent-decodes the resource URI that pythonfmu would misread (ü, %, #, space)."""
    p = run_host(host, plant_fmu, tmp_path / "dir ü %41 #1", 0.01, 10, {"v_L_cmd": 0.1, "v_R_cmd": 0.1}, ("x",))
    (x,) = values_of(p)
    assert math.isclose(x, 0.01, abs_tol=1e-15)


def test_the_fmus_carry_the_loader_with_pythonfmus_binary_beside_it(plant_fmu):
    import zipfile

    with zipfile.ZipFile(plant_fmu) as archive:
        names = set(archive.namelist())
        loader = archive.read("binaries/linux64/RoverPlant.so")
    assert f"binaries/linux64/{build_fmus.PYTHONFMU_BINARY}" in names
    assert b"ROVER_COSIM_LIBPYTHON" in loader


def _fatal_lines(stderr):
    return [line for line in stderr.splitlines() if "status 4" in line]


def test_a_python_named_by_the_variable_that_cannot_load_is_one_line_through_the_logger(host, plant_fmu, tmp_path):
    p = run_host(host, plant_fmu, tmp_path, 0.01, 1, {}, ("x",), env={"ROVER_COSIM_LIBPYTHON": "/nonexistent/libpython3.11.so"})
    assert p.returncode == 1
    (line,) = _fatal_lines(p.stderr)
    assert "RoverPlant.so: cannot load the Python that ROVER_COSIM_LIBPYTHON names" in line
    assert "/nonexistent/libpython3.11.so" in line and "No such file" in line
    assert "set ROVER_COSIM_LIBPYTHON to the path of a Python 3 shared library" in line
    assert "undefined symbol" not in p.stderr


def test_the_variable_points_the_fmu_at_a_python(host, plant_fmu, tmp_path):
    libpython = build_fmus.build_libpython()
    if not libpython:
        pytest.skip("this Python has no shared libpython to point at")
    p = run_host(host, plant_fmu, tmp_path, 0.01, 10, {"v_L_cmd": 0.1, "v_R_cmd": 0.1}, ("x",),
                 env={"ROVER_COSIM_LIBPYTHON": libpython})
    assert values_of(p) == [pytest.approx(0.01, abs=1e-15)]


def _hide_every_libpython_script(paths, command):
    """A shell script that runs ``command`` in a mount namespace where every file in ``paths`` is empty."""
    mounts = " && ".join(f"mount --bind /dev/null {shlex_quote(p)}" for p in paths)
    return ["unshare", "--mount", "sh", "-c", f"{mounts} && exec \"$@\"", "sh", *command]


def shlex_quote(text):
    import shlex
    return shlex.quote(str(text))


def _libpython_files():
    """Every libpython3.X shared library the loader could find on this machine."""
    found = set()
    libpython = build_fmus.build_libpython()
    if libpython:
        found.add(Path(libpython))
    for folder in ("/lib", "/usr/lib", "/lib64", "/usr/lib64", "/lib/x86_64-linux-gnu", "/usr/lib/x86_64-linux-gnu",
                   "/usr/local/lib"):
        found.update(p for p in Path(folder).glob("libpython3.*.so.1.0") if p.is_file())
    return sorted(found)


def _can_hide_files():
    if shutil.which("unshare") is None:
        return False
    probe = subprocess.run(["unshare", "--mount", "sh", "-c", "mount --bind /dev/null /dev/null"],
                           capture_output=True)
    return probe.returncode == 0


@pytest.mark.parametrize("logger", [True, False], ids=["through the FMI logger", "on stderr without a logger"])
def test_no_python_at_all_is_one_line_saying_what_was_looked_for(host, plant_fmu, tmp_path, logger):
    """A machine without libpython, made by hiding every libpython file in a mount namespace."""
    if not _can_hide_files():
        pytest.skip("cannot make a mount namespace here (unshare --mount is not permitted), so libpython "
                    "cannot be hidden")
    md, vr = _refs(plant_fmu)
    unzipped = Path(extract(str(plant_fmu), str(tmp_path)))
    binary = unzipped / "binaries" / "linux64" / "RoverPlant.so"
    command = [str(host), str(binary), (unzipped / "resources").as_uri(), md.guid, "0.01", "1", "", str(vr["x"])]
    if not logger:
        command.append("nologger")
    p = subprocess.run(_hide_every_libpython_script(_libpython_files(), command), capture_output=True, text=True,
                       env={"PATH": "/usr/bin:/bin"}, timeout=60)
    assert p.returncode == 1, p.stderr
    lines = [line for line in p.stderr.splitlines() if "libpython" in line]
    assert len(lines) == 1, p.stderr
    (line,) = lines
    if logger:
        assert "status 4" in line
    assert "RoverPlant.so: this pythonfmu FMU needs a Python 3 shared library (libpython) and found none" in line
    assert "looked for: " in line and "libpython3.11.so.1.0" in line and "libpython3.10.so.1.0" in line
    assert "set ROVER_COSIM_LIBPYTHON to its path" in line
    assert "undefined symbol" not in p.stderr


def test_a_log_message_with_printf_conversions_reaches_the_host_as_text(host, faulty_fmu_with_loader, tmp_path):
    """pythonfmu hands its text to the logger as the printf format; the loader escapes every '%'.

    The C host formats the message, as FMI says a host does: without the escaping
    "%s%s%s %n" would read garbage arguments (and %n would write through one).
    """
    p = run_host(host, faulty_fmu_with_loader, tmp_path, 0.1, 20, {}, ("v_L_cmd",), integers={"mode": 3})
    assert p.returncode == 0, p.stderr
    assert "bad %s%s%s value %n at t = 100%" in p.stderr


@pytest.fixture(scope="module")
def debian_venv(tmp_path_factory):
    """A venv of Debian's /usr/bin/python3.11 that sees this environment's packages (no network)."""
    if not DEBIAN_PYTHON.is_file():
        pytest.skip(f"{DEBIAN_PYTHON} is not installed (Debian's Python, with libpython linked into the executable)")
    if Path(sys.executable).resolve() == DEBIAN_PYTHON.resolve() or sys.prefix != sys.base_prefix and \
            Path(sys.base_prefix) == Path("/usr"):
        pytest.skip("the tests already run under Debian's Python")
    venv = tmp_path_factory.mktemp("debian-venv")
    subprocess.run([str(DEBIAN_PYTHON), "-m", "venv", "--without-pip", str(venv)], check=True, capture_output=True)
    purelib = subprocess.run([str(venv / "bin" / "python"), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                             check=True, capture_output=True, text=True).stdout.strip()
    ours = sysconfig.get_paths()["purelib"]
    # addsitedir also runs that folder's .pth files (the editable install's finder, if any)
    Path(purelib, "rover_cosim_host_packages.pth").write_text(f"import site; site.addsitedir({ours!r})\n")
    return venv / "bin" / "python"


CLOSED_LOOP = """
import json, sys
from rover_cosim.scenario import RunConfig, prepare, run_case
case = prepare(RunConfig(path="II", stop_time=2.0, plant=sys.argv[1], controller=sys.argv[2]))
result, metrics, _ = run_case(case)
maps = open("/proc/self/maps").read()
print(json.dumps({"version": sys.version.split()[0], "executable": sys.executable,
                  "x": result["x"][-1], "y": result["y"][-1], "max_error": metrics.max_error,
                  "libpython": sorted({l.split()[-1] for l in maps.splitlines() if "/libpython3" in l})}))
"""


def test_a_closed_loop_through_fmpy_under_debians_static_python(debian_venv, plant_fmu, controller_fmu, tmp_path):
    from rover_cosim.scenario import RunConfig, prepare, run_case

    p = subprocess.run([str(debian_venv), "-c", CLOSED_LOOP, str(plant_fmu), str(controller_fmu)],
                       capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    got = json.loads(p.stdout.splitlines()[-1])
    assert got["version"].startswith("3.11.") and got["version"] != sys.version.split()[0] or \
        got["executable"] != sys.executable
    assert got["libpython"] == [], "a second libpython was loaded into a Python that has one"
    result, metrics, _ = run_case(prepare(RunConfig(path="II", stop_time=2.0, plant=plant_fmu,
                                                    controller=controller_fmu)))
    assert math.isclose(got["x"], result["x"][-1], rel_tol=0, abs_tol=1e-12)
    assert math.isclose(got["y"], result["y"][-1], rel_tol=0, abs_tol=1e-12)
    assert math.isclose(got["max_error"], metrics.max_error, rel_tol=1e-9, abs_tol=1e-15)


def test_in_this_python_the_loader_uses_the_running_interpreter(plant_fmu, tmp_path):
    """fmpy in this process: the one libpython mapped (if any) is the interpreter's own."""
    before = _mapped_libpythons()
    run_fmpy(plant_fmu, tmp_path, 0.01, 10, {"v_L_cmd": 0.1, "v_R_cmd": 0.1}, ("x",))
    assert _mapped_libpythons() == before


def _mapped_libpythons():
    with open("/proc/self/maps") as maps:
        return sorted({line.split()[-1] for line in maps if "/libpython3" in line})


# -- threads ---------------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def threads_host(tmp_path_factory):
    return compile_host(THREADS_SOURCE, tmp_path_factory.mktemp("c_host") / "fmi2_threads")


def _component(fmu, folder):
    """(model description, binary, resource URI, {name: value reference}) of ``fmu`` in ``folder``.

    Extracted there unless a job before extracted it: jobs naming one folder share one binary.
    """
    folder = Path(folder)
    if not (folder / "binaries").is_dir():
        extract(str(fmu), str(folder))
    md = read_model_description(str(fmu))
    binary = folder / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
    return md, binary, (folder / "resources").as_uri(), {v.name: v.valueReference for v in md.modelVariables}


def single_job(fmu, folder, step, n, sets, gets):
    """A fmi2_threads job file's text: one FMU, ``sets`` (parameters before setup, inputs after init)."""
    md, binary, uri, vr = _component(fmu, folder)
    kind = {v.name: (v.causality, v.type) for v in md.modelVariables}
    lines = [f"step {step!r}", f"steps {n}", f"fmu c {binary} {uri} {md.guid}"]
    for name, value in sets.items():
        causality, type_ = kind[name]
        word = "input" if causality == "input" else "seti" if type_ == "Integer" else "set"
        lines.append(f"{word} c {vr[name]} {value!r}")
    lines += [f"get c {vr[name]}" for name in gets]
    return "\n".join(lines) + "\n"


def figure3_job(plant, controller, trajectory, folders, stop_time=1.0, step=0.001, path="II"):
    """A fmi2_threads job: the Figure 3 loop as `rover-cosim export` writes it (parameters, connections, order).

    ``folders`` maps instance -> extraction folder: the same folder for two jobs means the same binary.
    """
    from rover_cosim.diagram import FIGURE3_ORDER
    from rover_cosim.export import system_for
    from rover_cosim.scenario import RunConfig, prepare

    spec = system_for(prepare(RunConfig(path=path, stop_time=stop_time, step=step, plant=plant,
                                        controller=controller)), trajectory)
    lines = [f"step {step!r}", f"steps {round(stop_time / step)}"]
    refs = {}
    for name, (fmu, parameters) in spec.instances.items():
        md, binary, uri, refs[name] = _component(fmu, folders[name])
        lines.append(f"fmu {name} {binary} {uri} {md.guid}")
        for p, (kind, value) in parameters.items():
            lines.append(f"{'seti' if kind == 'Integer' else 'set'} {name} {refs[name][p]} {value!r}")
    for src, dst in spec.connections:
        (a, pa), (b, pb) = src.split("."), dst.split(".")
        lines.append(f"connect {a} {refs[a][pa]} {b} {refs[b][pb]}")
    lines.append("order " + " ".join(FIGURE3_ORDER))
    lines += [f"get plant {refs['plant'][p]}" for p in ("x", "y", "theta")]
    lines += [f"get controller {refs['controller'][p]}" for p in ("v_L_cmd", "v_R_cmd")]
    return "\n".join(lines) + "\n"


def run_threads(exe, mode, jobs, timeout=300):
    """Run fmi2_threads with an empty environment; return {job index: [values]}."""
    p = subprocess.run([str(exe), mode, *map(str, jobs)], capture_output=True, text=True, env=CLEAN_ENV,
                       timeout=timeout)
    assert p.returncode == 0, f"fmi2_threads {mode}: exit status {p.returncode}\n{p.stdout}\n{p.stderr[-3000:]}"
    results = {}
    for line in p.stdout.splitlines():
        label, _, values = line.partition(":")
        results[int(label.split()[1])] = [float(v) for v in values.split()]
    assert sorted(results) == list(range(len(jobs))), p.stdout
    return results


CONTROLLERS = ("IntegralController", "KanayamaController", "PIDController", "SlidingModeController")


def test_threads_run_every_fmu_and_four_loops_at_once_as_one_after_another(threads_host, fmu_dir, tmp_path):
    """11 threads at once, each with FMUs of its own: the seven FMUs alone, and Figure 3 (1 s of path II)
    with each of the four controllers.  Bit for bit the results of the same jobs run one after another:
    each thread's FMUs are instances of their own, and Python's GIL serializes their calls, so nothing
    one thread does can change another's numbers."""
    jobs = []
    for i, (name, step, n, sets, gets) in enumerate(SINGLE_CASES):
        jobs.append(tmp_path / f"single{i}.txt")
        jobs[-1].write_text(single_job(fmu_dir / f"{name}.fmu", tmp_path / f"s{i}", step, n, sets, gets))
    for controller in CONTROLLERS:
        folders = {inst: tmp_path / f"{controller}_{inst}" for inst in ("trajectory", "controller", "plant")}
        jobs.append(tmp_path / f"loop_{controller}.txt")
        jobs[-1].write_text(figure3_job(fmu_dir / "RoverPlant.fmu", fmu_dir / f"{controller}.fmu",
                                        fmu_dir / "TrajectorySource.fmu", folders))
    at_once = run_threads(threads_host, "parallel", jobs)
    in_turn = run_threads(threads_host, "sequential", jobs)
    assert at_once == in_turn
    loops = [at_once[len(SINGLE_CASES) + i] for i in range(len(CONTROLLERS))]
    for controller, (x, y, theta, v_l, v_r) in zip(CONTROLLERS, loops):   # 1 s along path II, on the path
        assert math.hypot(x - 2.0, y - 1.4142) < 0.2 and 0.05 < v_l < 0.28 and 0.05 < v_r < 0.28, (controller, x, y)
    assert len({tuple(v) for v in loops}) == len(CONTROLLERS), "the four controllers gave the same numbers"


@pytest.mark.parametrize("binary", ["one binary", "one extraction each"])
def test_threads_run_the_same_fmus_at_once(threads_host, fmu_dir, tmp_path, binary):
    """Four threads run Figure 3 with the same FMUs: from one extracted binary (one loader, four instances of
    each FMU at once), or each from its own extraction (four copies of each binary).  All equal the run alone."""
    jobs = []
    for i in range(4):
        tag = "shared" if binary == "one binary" else f"own{i}"
        folders = {inst: tmp_path / f"{tag}_{inst}" for inst in ("trajectory", "controller", "plant")}
        jobs.append(tmp_path / f"job{i}.txt")
        jobs[-1].write_text(figure3_job(fmu_dir / "RoverPlant.fmu", fmu_dir / "IntegralController.fmu",
                                        fmu_dir / "TrajectorySource.fmu", folders))
    alone = run_threads(threads_host, "sequential", jobs[:1])[0]
    at_once = run_threads(threads_host, "parallel", jobs)
    assert all(at_once[i] == alone for i in range(4)), (at_once, alone)


#: The bound on memory growth over instantiate/free cycles 100 to 1000, KiB.  Measured here: ~200 KiB (the
#: interpreter's allocator settling; it stops growing by ~10 000 cycles).  Without the loader's reuse of freed
#: instances, pythonfmu 0.7.0 leaked ~17 KiB per cycle (15 MiB over these 900); any leak of 1.2 KiB or more
#: per cycle exceeds the bound.
RSS_GROWTH_BOUND_KIB = 1024


def test_instantiating_and_freeing_1000_times_keeps_memory_bounded(threads_host, plant_fmu, tmp_path):
    job = tmp_path / "plant.txt"
    job.write_text(single_job(plant_fmu, tmp_path / "p", 0.01, 10, {"v_L_cmd": 0.1, "v_R_cmd": 0.2}, ("x",)))
    p = subprocess.run([str(threads_host), "cycles=1000", str(job)], capture_output=True, text=True, env=CLEAN_ENV,
                       timeout=300)
    assert p.returncode == 0, p.stderr   # the host also checks that every cycle gives the first one's x
    rss = {int(w[1]): int(w[3]) for w in (line.split() for line in p.stdout.splitlines()) if w[0] == "cycle"}
    assert set(rss) >= {1, 100, 1000}, p.stdout
    growth = rss[1000] - rss[100]
    assert growth < RSS_GROWTH_BOUND_KIB, f"RSS grew {growth} KiB from cycle 100 to 1000: {rss}"
    (x,) = [float(v) for v in p.stdout.split("job 0:")[1].split()]
    assert math.isclose(x, 0.15 / (0.1 / 0.277) * math.sin(0.1 / 0.277 * 0.1), abs_tol=1e-12)


if os.name != "posix" or sys.platform != "linux":  # pragma: no cover
    pytest.skip("the loader is for Linux", allow_module_level=True)


def test_unloading_an_fmu_never_waits_for_pythons_gil(threads_host, fmu_dir, tmp_path):
    """dlclose runs the loader's destructor under the dynamic linker's lock; a thread that holds the GIL may be
    waiting for that lock (Python's import of an extension module dlopens with the GIL held).  An unload that
    needed the GIL then deadlocked a threaded host: one thread unloading an FMU, another instantiating one
    (seen: the threads test above hung).  So the unload must finish while another thread holds the GIL; the
    freed instances the loader keeps idle are then left to the process instead of freed."""
    job = tmp_path / "loop.txt"
    job.write_text(figure3_job(fmu_dir / "RoverPlant.fmu", fmu_dir / "IntegralController.fmu",
                               fmu_dir / "TrajectorySource.fmu",
                               {inst: tmp_path / inst for inst in ("trajectory", "controller", "plant")},
                               stop_time=0.01))
    p = subprocess.run([str(threads_host), "unload-holding-gil", str(job)], capture_output=True, text=True,
                       env=CLEAN_ENV, timeout=120)
    assert p.stdout.splitlines()[-1:] == ["unloaded while the GIL was held"], (p.returncode, p.stdout, p.stderr[-2000:])
    assert p.returncode == 0, p.stderr[-2000:]
