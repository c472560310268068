"""Shared fixtures: the FMUs are built once per test session, from the sources under test."""
from pathlib import Path

import pytest

from rover_cosim_build import build_fmus


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("fmus")
    build_fmus.build(out)
    return out


@pytest.fixture(scope="session")
def plant_fmu(fmu_dir):
    return fmu_dir / "RoverPlant.fmu"


@pytest.fixture(scope="session")
def controller_fmu(fmu_dir):
    return fmu_dir / "IntegralController.fmu"


@pytest.fixture(scope="session")
def faulty_fmu(tmp_path_factory):
    """tests/fmus/faulty_controller.py built with pythonfmu: fails on purpose at t >= fail_time."""
    from pythonfmu import FmuBuilder

    out = tmp_path_factory.mktemp("faulty")
    return Path(FmuBuilder.build_FMU(Path(__file__).parent / "fmus" / "faulty_controller.py", dest=out))


@pytest.fixture(scope="session")
def faulty_fmu_with_loader(faulty_fmu, tmp_path_factory):
    """The faulty controller with rover-cosim's loader as its Linux binary (needs a C compiler)."""
    import shutil

    if shutil.which("gcc") is None and shutil.which("cc") is None:
        pytest.skip("no C compiler: FMUs carry no loader")
    return build_fmus.install_loader(faulty_fmu, tmp_path_factory.mktemp("faulty_loader") / "FaultyController.fmu")
