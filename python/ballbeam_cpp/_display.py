"""How results show themselves in Jupyter and IPython, and the optional data libraries.

A result describes itself once, as a :class:`Summary` (a title, a status and tables of text),
which renders as HTML for ``_repr_html_`` (every text escaped) and as plain text for
``_repr_pretty_``. :func:`trajectory_figure` draws a small inline PNG when matplotlib is
installed; :func:`require` imports pandas or xarray, or says which extra installs it.
"""

from __future__ import annotations

import base64
import html
import importlib
import io
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Final

import numpy as np
import numpy.typing as npt

#: Size (width, height) in inches and resolution of the inline figure: 600 x 160 pixels.
FIGURE_SIZE_IN: Final[tuple[float, float]] = (7.5, 2.0)
FIGURE_DPI: Final[int] = 80

#: Colour of the status: converged / all well, and failed.
_COLOURS: Final[dict[bool, str]] = {True: "#1a7f37", False: "#cf222e"}

#: What :meth:`Summary.html` and :meth:`Summary.text` show for a missing value.
MISSING: Final[str] = "-"

#: The inline figure's panels: title, row of ``x`` (``None``: the control) and its limit.
_PANELS: Final[tuple[tuple[str, int | None, str], ...]] = (
    ("ball position $r$ [m]", 0, "r_max"),
    (r"beam angle $\theta$ [rad]", 2, "theta_max"),
    ("control $u$ [rad/s$^2$]", None, "umax"),
)

_Vector = npt.NDArray[np.float64]
#: A trajectory to draw: its label, times (n,), states (4, n) and controls (n,).
Line = tuple[str, _Vector, _Vector, _Vector]


def require(module: str, extra: str, purpose: str) -> Any:
    """Import an optional library, or say which extra of ballbeam-cpp installs it.

    Parameters
    ----------
    module : str
        The library's module, such as ``"pandas"``.
    extra : str
        The extra of ``ballbeam-cpp`` that installs it, such as ``"pandas"``.
    purpose : str
        What needs it, for the message (``"Solution.to_pandas"``).

    Returns
    -------
    module
        The imported module.

    Raises
    ------
    ImportError
        If ``module`` cannot be imported: ``"<purpose> needs <module> (<why>); install it
        with: pip install "ballbeam-cpp[<extra>]"``.
    """
    try:
        return importlib.import_module(module)
    except ImportError as error:
        raise ImportError(
            f"{purpose} needs {module} ({error}); "
            f'install it with: pip install "ballbeam-cpp[{extra}]"'
        ) from error


def number(value: object, digits: int = 6) -> str:
    """``value`` as text: a float to ``digits`` significant digits, ``None`` as :data:`MISSING`."""
    if value is None:
        return MISSING
    if isinstance(value, (float, np.floating)):
        return f"{value:.{digits}g}"
    return str(value)


@dataclass(frozen=True)
class Table:
    """Rows of text under a ``header``; without a header, each row's first cell heads it."""

    rows: tuple[tuple[str, ...], ...]
    header: tuple[str, ...] = ()

    def html(self) -> str:
        """The table as an HTML ``<table>``, its text escaped."""
        head = _html_row(self.header, "th", "th") if self.header else ""
        first = "td" if self.header else "th"
        body = "".join(_html_row(row, first, "td") for row in self.rows)
        return f"<table>{head and f'<thead>{head}</thead>'}<tbody>{body}</tbody></table>"

    def text(self) -> list[str]:
        """The table as lines of text in aligned columns, a rule under the header."""
        lines = [self.header, *self.rows] if self.header else list(self.rows)
        if not lines:
            return []
        widths = [max(map(len, column)) for column in zip(*lines)]
        text = [
            "  ".join(cell.ljust(w) for cell, w in zip(line, widths)).rstrip() for line in lines
        ]
        if self.header:
            text.insert(1, "  ".join("-" * width for width in widths))
        return text


def _html_row(cells: Sequence[str], first: str, rest: str) -> str:
    tags = [first, *([rest] * (len(cells) - 1))]
    return "<tr>" + "".join(f"<{t}>{html.escape(c)}</{t}>" for t, c in zip(tags, cells)) + "</tr>"


@dataclass(frozen=True)
class Summary:
    """What a result shows of itself: a ``title``, a ``status`` (``ok`` or not) and tables."""

    title: str
    status: str
    ok: bool
    tables: tuple[Table, ...]

    def html(self, figure: str = "") -> str:
        """The summary as an HTML fragment, ``figure`` (markup, or empty) after the tables."""
        status = f'<span style="color:{_COLOURS[self.ok]}">{html.escape(self.status)}</span>'
        heading = f"<p><strong>{html.escape(self.title)}</strong>: {status}</p>"
        tables = "".join(table.html() for table in self.tables)
        return f'<div class="ballbeam-cpp">{heading}{tables}{figure}</div>'

    def text(self) -> str:
        """The summary as plain text: ``title: status``, then each table after a blank line."""
        lines = [f"{self.title}: {self.status}"]
        for table in self.tables:
            lines += ["", *table.text()]
        return "\n".join(lines)


def _view(first: npt.ArrayLike, levels: Sequence[float]) -> tuple[float, float] | None:
    """The y range of a panel: the first line's and the limits', a quarter wider on each side
    (so that a diverging run does not squash the others); ``None`` (automatic) if empty."""
    values = np.concatenate((np.asarray(first, dtype=np.float64), levels))
    values = values[np.isfinite(values)]
    if values.size == 0:
        return None
    low, high = float(values.min()), float(values.max())
    margin = 0.25 * (high - low) or 0.5 * max(abs(high), 1.0)
    return low - margin, high + margin


def trajectory_figure(lines: Sequence[Line], limits: Mapping[str, float]) -> str:
    """A small PNG of ``r``, ``theta`` and ``u`` over ``t``, as an HTML ``<img>``.

    Parameters
    ----------
    lines : sequence of (label, t, x, u)
        The trajectories, the first drawn in black and setting each panel's range; those
        with fewer than two points are left out, and the legend is shown for more than one.
    limits : mapping of str to float
        The problem's limits (``umax``, ``theta_max``, ``r_max``), drawn dotted.

    Returns
    -------
    str
        ``<img alt=... src="data:image/png;base64,...">``, :data:`FIGURE_SIZE_IN` at
        :data:`FIGURE_DPI`; empty if matplotlib is not installed or nothing is drawn.
    """
    drawn = [line for line in lines if line[1].size >= 2]
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        return ""
    if not drawn:
        return ""
    figure = Figure(figsize=FIGURE_SIZE_IN, dpi=FIGURE_DPI, layout="constrained")
    FigureCanvasAgg(figure)
    for ax, (title, row, limit) in zip(figure.subplots(1, len(_PANELS)), _PANELS):
        ax.set_title(title, fontsize="small")
        ax.tick_params(labelsize="x-small")
        ax.set_xlabel("$t$ [s]", fontsize="x-small")
        handles = [
            ax.plot(t, u if row is None else x[row], color=f"C{i - 1}" if i else "k", lw=1.0)[0]
            for i, (_, t, x, u) in enumerate(drawn)
        ]
        levels = (-limits[limit], limits[limit]) if limit in limits else ()
        for level in levels:
            ax.axhline(level, color="0.4", linestyle=":", linewidth=0.8)
        ax.set_ylim(_view(handles[0].get_ydata(), levels))
    if len(drawn) > 1:  # labels given, not taken from the lines: so "_name" shows too
        labels = [label.replace("$", r"\$") for label, *_ in drawn]  # "$" would start mathtext
        figure.axes[-1].legend(handles, labels, fontsize="xx-small")
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=FIGURE_DPI)
    data = base64.b64encode(buffer.getvalue()).decode("ascii")
    return f'<img alt="r, theta and u over t" src="data:image/png;base64,{data}">'
