"""The progress of one run as its steps are done: a line rewritten on a terminal, nothing elsewhere.

The progress of a sweep, case by case, is :mod:`rover_cosim.sweep.progress`.
"""
import sys


class RunProgress:
    """``progress(k, n)`` for :func:`rover_cosim.supervise.run_supervised`: the share done and the time reached.

    On a terminal, one line on ``stream`` rewritten as the steps are done, such as
    ``  42 %  t = 12.6 s``, and wiped by :meth:`done`; on anything else (a pipe, a
    file) nothing, so that a script sees only the outcome.

    Parameters
    ----------
    stop_time : float
        The run's stop time, s.
    stream : file, optional
        Where the line goes (default ``sys.stderr``).
    """

    def __init__(self, stop_time, stream=None):
        self.stop_time = stop_time
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty()

    def __call__(self, k, n):
        if self.enabled:
            self.stream.write(f"\r  {100 * k // n:3d} %  t = {self.stop_time * k / n:.1f} s")
            self.stream.flush()

    def done(self):
        """Wipe the line (the run has ended)."""
        if self.enabled:
            self.stream.write("\r" + " " * 40 + "\r")
