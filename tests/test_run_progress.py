"""The progress line of one `rover-cosim run` (rover_cosim.progress.RunProgress): on a terminal only."""
import io

from rover_cosim.progress import RunProgress


class _Stream(io.StringIO):
    def __init__(self, tty):
        super().__init__()
        self.tty = tty

    def isatty(self):
        return self.tty


def test_on_a_terminal_one_line_is_rewritten_then_wiped():
    stream = _Stream(True)
    progress = RunProgress(30.0, stream=stream)
    progress(0, 200)
    progress(84, 200)
    progress(200, 200)
    assert stream.getvalue() == "\r    0 %  t = 0.0 s\r   42 %  t = 12.6 s\r  100 %  t = 30.0 s", stream.getvalue()
    progress.done()
    assert stream.getvalue().endswith("\r" + " " * 40 + "\r"), "done() wipes the line"
    assert "\n" not in stream.getvalue(), "one line, rewritten"


def test_piped_it_says_nothing():
    stream = _Stream(False)
    progress = RunProgress(30.0, stream=stream)
    progress(84, 200)
    progress.done()
    assert stream.getvalue() == "", "a script sees only the outcome"
