"""Build the rover-cosim FMUs with pythonfmu, reproducibly.

Each FMU gets exactly its own code.  The script and the packages it imports
(``rover_models``, ``rover_fmi``) are bundled under names that carry a hash of
their content, e.g. ``rover_plant_1a2b3c4d5e`` and ``rover_models_1a2b3c4d5e``.
Python keeps one module per name per process, so without this an FMU built from
older sources, loaded next to the master (which imports ``rover_models``) or
next to another FMU, would silently run someone else's code.

Builds are byte-reproducible: the GUID is derived from the content, the model
description carries no date, and the zip entries are sorted with fixed
timestamps and permissions.

Usage::

    python -m rover_cosim_build.build_fmus --out build/fmus [NAME ...]
"""
import argparse
import hashlib
import importlib.resources
import re
import subprocess
import sys
import tempfile
import uuid
import zipfile
from pathlib import Path

import pythonfmu

#: modelIdentifier -> slave script in fmu_src/.
FMUS = {
    "RoverPlant": "rover_plant.py",
    "IntegralController": "integral_controller.py",
    "KanayamaController": "kanayama_controller.py",
    "TrajectorySource": "trajectory_source.py",
    "PIDController": "pid_controller.py",
    "SlidingModeController": "sliding_mode_controller.py",
    "PoseSensor": "pose_sensor.py",
}

#: Packages bundled into every FMU, renamed with the build hash.
BUNDLED_PACKAGES = ("rover_models", "rover_fmi")

_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


def _source_dir():
    return Path(str(importlib.resources.files("rover_fmu_src")))


def _package_dir(name):
    return Path(str(importlib.resources.files(name)))


def _package_files(name):
    root = _package_dir(name)
    return sorted(p for p in root.rglob("*.py") if "__pycache__" not in p.parts)


def build_hash(script):
    """Content hash of everything that goes into one FMU's Python code."""
    digest = hashlib.sha256()
    digest.update(f"pythonfmu {pythonfmu.__version__}\n".encode())
    digest.update(Path(__file__).read_bytes())
    digest.update(script.read_bytes())
    for package in BUNDLED_PACKAGES:
        root = _package_dir(package)
        for path in _package_files(package):
            digest.update(path.relative_to(root).as_posix().encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:10]


def _rename_imports(source, suffix):
    for package in BUNDLED_PACKAGES:
        source = re.sub(rf"\b{package}\b", f"{package}_{suffix}", source)
    return source


def _stage(script, stage):
    """Copy the script and bundled packages into ``stage`` under hashed names."""
    suffix = build_hash(script)
    staged_script = stage / f"{script.stem}_{suffix}.py"
    staged_script.write_text(_rename_imports(script.read_text(), suffix))
    extras = []
    for package in BUNDLED_PACKAGES:
        root = _package_dir(package)
        target = stage / f"{package}_{suffix}"
        for path in _package_files(package):
            dest = target / path.relative_to(root)
            dest.parent.mkdir(parents=True, exist_ok=True)
            dest.write_text(_rename_imports(path.read_text(), suffix))
        extras.append(target)
    return staged_script, extras


def _normalize(raw, dest):
    """Rewrite the FMU zip so that the same sources always give the same bytes."""
    with zipfile.ZipFile(raw) as zin:
        entries = {name: zin.read(name) for name in zin.namelist() if not name.endswith("/")}
    xml = entries["modelDescription.xml"].decode("utf-8")
    blank = re.sub(r'guid="[^"]*"', 'guid=""', xml, count=1)
    digest = hashlib.sha256(blank.encode())
    for name in sorted(entries):
        if name != "modelDescription.xml":
            digest.update(name.encode())
            digest.update(entries[name])
    guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, "rover-cosim:" + digest.hexdigest())) + "}"
    entries["modelDescription.xml"] = blank.replace('guid=""', f'guid="{guid}"', 1).encode("utf-8")
    with zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zout:
        for name in sorted(entries):
            info = zipfile.ZipInfo(name, date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            info.create_system = 3  # unix, so the attributes above mean the same everywhere
            zout.writestr(info, entries[name])
    return guid


def build_one(model_identifier, out_dir):
    """Build one FMU into ``out_dir`` in this process; return its path."""
    script = _source_dir() / FMUS[model_identifier]
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="rover_cosim_build_") as tmp:
        tmp = Path(tmp)
        stage = tmp / "stage"
        stage.mkdir()
        staged_script, extras = _stage(script, stage)
        raw = pythonfmu.FmuBuilder.build_FMU(staged_script, dest=tmp / "raw", project_files=extras)
        dest = out_dir / f"{model_identifier}.fmu"
        _normalize(raw, dest)
    return dest


def build(out_dir, names=None):
    """Build FMUs into ``out_dir`` in a child process; return their paths.

    pythonfmu imports the model script to write its model description; a child
    process keeps those imports (and pythonfmu's sys.path changes) out of the caller.
    """
    names = list(FMUS) if names is None else list(names)
    unknown = [n for n in names if n not in FMUS]
    if unknown:
        raise ValueError(f"unknown FMU {', '.join(unknown)}; known: {', '.join(FMUS)}")
    out_dir = Path(out_dir)
    proc = subprocess.run([sys.executable, "-m", "rover_cosim_build.build_fmus", "--out", str(out_dir), *names],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"building {', '.join(names)} failed:\n{proc.stderr.strip()}")
    return [out_dir / f"{n}.fmu" for n in names]


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m rover_cosim_build.build_fmus", description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="build/fmus", help="output folder (default: build/fmus)")
    parser.add_argument("names", nargs="*", metavar="NAME",
                        help=f"FMUs to build (default: all of {', '.join(FMUS)})")
    args = parser.parse_args(argv)
    unknown = [n for n in args.names if n not in FMUS]
    if unknown:
        parser.error(f"unknown FMU {', '.join(unknown)}; known: {', '.join(FMUS)}")
    for name in args.names or FMUS:
        print(build_one(name, args.out))


if __name__ == "__main__":
    main()
