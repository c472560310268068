"""Generated prose: Jinja2 templates beside their modules, filled from a context of numbers.

A report module (``report.py``, ``benchmark_report.py``) computes a context dict
from its results: the values, already selected, and the small facts and
choices that are logic, under names that say what they are.  The sentences are
in ``system/templates/NAME.j2`` (package data, read with
:mod:`importlib.resources`, so that an installed package has them), rendered
by :func:`render`.  One :class:`jinja2.Environment` serves every template:

- ``StrictUndefined``: a value missing from the context is an error, never an
  empty string, also when it is passed to a format;
- a float, a bool or None printed as it is (``{{ x }}``) is an error too: a
  number reaches the page only through one of the formats below, so that the
  page says exactly what the format says;
- no autoescape (the output is Markdown), ``keep_trailing_newline``, and
  ``trim_blocks``/``lstrip_blocks``, so that a ``{% ... %}`` line leaves no
  line behind and every other template line is one output line.

The formats are the project's, as filters: ``{{ r.max_error_m | m }}``,
``{{ r.saturated_fraction | pct }}``, ``{{ flag | yes }}``, ``{{ v | g }}``,
``{{ v | fmt(".5f") }}`` (any Python format spec), ``{{ t | ms(".2f") }}``
(seconds shown in ms), ``{{ d | mm(".2f") }}``, ``{{ d | cm }}`` (metres shown in mm, cm),
``{{ f | share }}`` (a percentage that says "< 0.1 %" rather than round a non-zero share to 0),
``{{ d | points }}`` (a difference of shares in percentage points, the number only),
``{{ ratio | times }}``, ``{{ ratios | times_all }}`` (a list of ratios in one format), ``{{ names | and_list }}``, ``{{ items | plural }}``, ``{{ name | capital }}``
and ``{{ v | repr }}`` (a value as Python writes it, for code on the page).
"""
import functools
from importlib import resources

import jinja2

#: Where the templates are, inside this package (system/templates/ in the repository).
TEMPLATES = "templates"


# -- the project's number formats (the filters) ----------------------------------------------------

def m(value):
    """A length for the tables: 3 significant digits, scientific below 1 cm."""
    return f"{value:#.3g} m" if value >= 1e-2 else f"{value:.2e} m"


def pct(fraction, spec=".1f"):
    """A fraction as a percentage: ``pct(0.987)`` is "98.7 %"; ``spec`` is the format of the percentage."""
    return f"{100 * fraction:{spec}} %"


def yes(flag):
    """A bold **yes** or a plain no (for a value that is true or false, such as a non-zero fraction)."""
    return "**yes**" if flag else "no"


def g(value):
    """A number in the shortest form of Python's ``g`` (6 significant digits): 0.27778, 53.746, 1."""
    return f"{value:g}"


def fmt(value, spec):
    """``value`` in the Python format ``spec``, as in an f-string: ``fmt(x, ".5f")`` is ``f"{x:.5f}"``."""
    return format(value, spec)


def ms(seconds, spec="g"):
    """A time in seconds, shown in milliseconds: ``ms(0.04399, ".2f")`` is "43.99 ms"."""
    return f"{1e3 * seconds:{spec}} ms"


def mm(metres, spec="g"):
    """A length in metres, shown in millimetres (the number only): ``mm(0.005)`` is "5"."""
    return f"{1e3 * metres:{spec}}"


def cm(metres, spec="g"):
    """A length in metres, shown in centimetres (the number only): ``cm(0.01)`` is "1"."""
    return f"{1e2 * metres:{spec}}"


#: The smallest share :func:`share` shows (0.1 %); a share not 0 that rounds below it is "< 0.1 %".
SMALLEST_SHARE_SHOWN = 0.001


def share(fraction):
    """A share of the steps or of a lap as in the tables: "4.0 %", "< 0.1 %" when it is not 0 but rounds to 0.0 %."""
    if 0 < fraction < SMALLEST_SHARE_SHOWN / 2:
        return f"< {pct(SMALLEST_SHARE_SHOWN)}"
    return pct(fraction)


def points(fraction, spec=".1f"):
    """A difference of two shares in percentage points (the number only): ``points(0.016)`` is "1.6"."""
    return f"{100 * fraction:{spec}}"


def times(ratio):
    """A ratio: "1.81×", "143×"; 1000 and above in scientific notation, "1.1e+03×"."""
    return f"{ratio:.3g}×" if ratio < 1000 else f"{ratio:.1e}×"


def times_all(ratios):
    """The ratios of one list in one format, each as :func:`times` writes one, but with 3 significant digits kept:
    "5.00×", "4.99×", "143×", "0.0654×" when all are below 1000, else all in scientific notation, "5.00e+05×",
    "1.99e+01×"; a list of text (one for each ratio)."""
    if all(r < 1000 for r in ratios):
        return [f"{r:#.3g}".rstrip(".") + "×" for r in ratios]
    return [f"{r:.2e}×" for r in ratios]


def capital(text):
    """``text`` with its first letter a capital (the rest as it is, unlike Jinja's ``capitalize``)."""
    text = str(text)
    return text[:1].upper() + text[1:]


def python_repr(value):
    """``value`` as Python writes it (``repr``): for values in code shown on the page, such as 20.0."""
    return repr(value)


def and_list(items):
    """"a", "a and b", "a, b and c" (each item as text)."""
    items = [str(i) for i in items]
    if len(items) <= 1:
        return "".join(items)
    return ", ".join(items[:-1]) + " and " + items[-1]


def plural(items, suffix="s"):
    """``suffix`` when there is more than one of ``items`` (a list or a count), else nothing."""
    count = items if isinstance(items, int) else len(items)
    return suffix if count > 1 else ""


FILTERS = {"m": m, "pct": pct, "yes": yes, "g": g, "fmt": fmt, "ms": ms, "mm": mm, "cm": cm, "share": share,
           "points": points, "times": times, "times_all": times_all, "capital": capital, "repr": python_repr, "and_list": and_list,
           "plural": plural}


# -- the environment -------------------------------------------------------------------------------

def _load(name):
    """(source, file name, up-to-date check) of template ``name`` from this package's templates folder."""
    source = resources.files(__package__).joinpath(TEMPLATES, name)
    try:
        text = source.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise jinja2.TemplateNotFound(name) from None
    return text, str(source), lambda: True


def _strict(function):
    """``function`` as a filter that refuses an undefined value (UndefinedError naming it) instead of formatting it."""
    @functools.wraps(function)
    def checked(*args):
        for arg in args:
            if isinstance(arg, jinja2.Undefined):
                arg._fail_with_undefined_error()
        return function(*args)
    return checked


def _finalize(value):
    """What ``{{ ... }}`` prints: text and counts as they are.

    Refused: an undefined value, even the one an inline ``x if c`` without ``else``
    gives when ``c`` is false (write ``else ""``); a float, bool or None (use a format).
    """
    if isinstance(value, jinja2.Undefined):
        value._fail_with_undefined_error()
    if value is None or isinstance(value, (bool, float)):
        raise TypeError(f"{value!r} ({type(value).__name__}) printed without a format: "
                        f"use one of the filters {', '.join(FILTERS)}")
    return value


def make_environment():
    """The Environment every template of the project is rendered in (see the module docstring)."""
    env = jinja2.Environment(loader=jinja2.FunctionLoader(_load), undefined=jinja2.StrictUndefined,
                             autoescape=False, keep_trailing_newline=True, trim_blocks=True, lstrip_blocks=True,
                             finalize=_finalize, auto_reload=False)
    env.filters.update({name: _strict(f) for name, f in FILTERS.items()})
    return env


ENVIRONMENT = make_environment()


def render(name, context):
    """Template ``name`` (e.g. "REPRODUCTION.md.j2") filled from ``context``.

    Raises
    ------
    jinja2.UndefinedError
        When the template uses a value that ``context`` does not have.
    TypeError
        When the template prints a float, bool or None without a format.
    """
    return ENVIRONMENT.get_template(name).render(context)
