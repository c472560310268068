"""Build FMUs into a checked output folder: the work of `rover-cosim build`.

rover-cosim's own FMUs (:func:`rover_cosim_build.build_fmus.build`, FMI 3.0:
:func:`rover_cosim_build.fmi3.build`) or the one slave class of a user's script
(:func:`rover_cosim_build.user_fmu.build`), each built in a child process.  Nothing
here prints: the build's notes go to ``log``.
"""
from pathlib import Path

#: Where `rover-cosim build` writes by default (FMI 3.0: rover_cosim_build.fmi3.DEFAULT_OUT).
DEFAULT_OUT = Path("build/fmus")


def build(script=None, out_dir=None, fmi=2, log=None):
    """Build rover-cosim's FMUs, or the FMU of ``script``, into ``out_dir``; return the paths written.

    In this order: with ``fmi=3`` pythonfmu3 must be importable; ``out_dir`` is
    checked (a script that is refused leaves no folder behind: its folder is
    made only by the build); then the build runs.

    Parameters
    ----------
    script : path, optional
        A pythonfmu (or, with ``fmi=3``, pythonfmu3) slave script; default: rover-cosim's own FMUs.
    out_dir : path, optional
        Default :data:`DEFAULT_OUT`, with ``fmi=3`` ``build/fmus3``.
    fmi : {2, 3}
    log : callable, optional
        ``log(line)``: the build's notes (e.g. that no C compiler was found).

    Returns
    -------
    list of pathlib.Path

    Raises
    ------
    rover_cosim_build.build_fmus.BuildError
        pythonfmu3 is missing (``fmi=3``), or the build itself failed.
    rover_cosim.errors.ConfigError
        ``script`` cannot be built (one line naming it and the cause).
    rover_cosim.errors.OutputPathError
        ``out_dir`` cannot be made or written.
    """
    from rover_cosim_build import build_fmus, fmi3

    from .errors import ConfigError
    from .outputs import output_folder

    fmi = int(fmi)
    if fmi == 3:
        fmi3.require_pythonfmu3()   # one line saying how to install it, before anything is written
    default = out_dir is None
    if default:
        out_dir = fmi3.DEFAULT_OUT if fmi == 3 else DEFAULT_OUT
    if script is None:
        output_folder(out_dir, parents=default)
        return list((fmi3 if fmi == 3 else build_fmus).build(out_dir, log=log))
    from rover_cosim_build import user_fmu

    output_folder(out_dir, parents=default, create=False)   # a refused script leaves no folder behind
    try:
        return [user_fmu.build(script, out_dir, log=log, fmi=fmi)]
    except user_fmu.ScriptError as exc:
        raise ConfigError(f"cannot build {exc}") from None
