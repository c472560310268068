"""How a benchmark script ends: its table flushed, then without the interpreter's teardown.

With pythonfmu FMUs loaded in the process, the teardown has been seen to abort
("corrupted double-linked list") after the table was printed, turning a
finished benchmark into a failure; ``rover-cosim`` ends the same way
(rover_cosim.cli.entry).  The scripts run as ``python benchmarks/NAME.py``, so
this module is importable beside them.
"""
import os
import sys


def end(code=0):
    """Flush stdout and stderr, then leave the process with ``code`` (0 for None), skipping the teardown."""
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    finally:
        os._exit(0 if code is None else int(code))
