"""SIGINT, SIGTERM and SIGHUP as stop requests that a supervising process reads when it is ready.

A handler that raises (Python's KeyboardInterrupt) can land anywhere: in the
middle of deleting a folder, of writing a sidecar, of a call into an FMU.  The
processes that supervise runs (``rover-cosim run`` and ``sweep``) therefore
only *record* a signal; :class:`StopSignals` also makes it wake up a
``multiprocessing.connection.wait`` at once (through a socket the signal
writes to), so nothing polls.  Every further signal is recorded too, and is
never lost or raised: cleanup runs to its end whatever arrives meanwhile.

Handlers are installed explicitly, whatever the process inherited: a shell or a
test harness that starts rover-cosim with SIGINT ignored must not make Ctrl-C
do nothing.
"""
import os
import signal
import socket
import threading

#: The signals that stop a run, and the exit status each gives (128 + number).
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
NAMES = {signal.SIGINT: "Ctrl-C", signal.SIGTERM: "SIGTERM", signal.SIGHUP: "SIGHUP"}


def describe(signum):
    """'Ctrl-C', 'SIGTERM', 'SIGSEGV', ..."""
    if signum in NAMES:
        return NAMES[signum]
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def exit_status(signum):
    return 128 + int(signum)


class StopSignals:
    """Record stop signals while active (a context manager; main thread only).

    ``received`` lists the signal numbers in arrival order.  ``reader`` is a
    socket that becomes readable when a signal arrives: give it to
    ``multiprocessing.connection.wait`` next to the connections you wait on,
    then call :meth:`drain`.
    """

    def __init__(self):
        self.received = []
        self._seen = 0
        self.reader, self._writer = socket.socketpair()
        self.reader.setblocking(False)
        self._writer.setblocking(False)
        self._previous = None

    def _on_signal(self, signum, frame):
        self.received.append(signum)

    def __enter__(self):
        if threading.current_thread() is not threading.main_thread():
            raise RuntimeError("StopSignals must be used on the main thread")
        self._previous = {s: signal.signal(s, self._on_signal) for s in STOP_SIGNALS}
        self._previous_fd = signal.set_wakeup_fd(self._writer.fileno(), warn_on_full_buffer=False)
        return self

    def __exit__(self, *exc):
        signal.set_wakeup_fd(self._previous_fd)
        for s, handler in self._previous.items():
            signal.signal(s, handler)
        self.reader.close()
        self._writer.close()

    @property
    def requested(self):
        return bool(self.received)

    @property
    def first(self):
        return self.received[0] if self.received else None

    def drain(self):
        """Empty the wake-up socket; return the signals received since the last drain."""
        try:
            while self.reader.recv(4096):
                pass
        except (BlockingIOError, InterruptedError, OSError):
            pass
        new = self.received[self._seen:]
        self._seen = len(self.received)
        return new


def die_with_parent():
    """Linux: this process gets SIGKILL when the process that started it dies.

    Supervised children and sweep workers use it, so that no simulation process
    outlives a supervisor that was killed outright (SIGKILL cannot be handled).
    """
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        PR_SET_PDEATHSIG = 1
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        # The parent may have died before prctl took effect: then we were re-parented.
    except (OSError, AttributeError):   # pragma: no cover - not Linux
        pass


def child_stop_handlers(stop):
    """In a simulation process: every stop signal appends its number to ``stop`` (the master's stop request)."""
    def on_signal(signum, frame):
        stop.append(signum)

    for s in STOP_SIGNALS:
        signal.signal(s, on_signal)


def parent_alive(pid):
    """True while the process ``pid`` exists (used by children to notice a vanished parent)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
