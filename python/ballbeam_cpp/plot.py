"""Figures and animation of ball-and-beam trajectories (the extra ``ballbeam-cpp[plot]``).

:func:`plot_solution` draws the paper's Figure 2 (Palmer & Feng 1999, Section 4), which
:func:`plot_comparison` overlays with controllers' runs; :func:`animate` draws the beam and
the ball; :func:`plot_sweep` draws ``J*`` over a sweep and :func:`plot_rating_map` the
controllers' ``J / J*`` over a rating map. matplotlib is imported only when
they are called (docs/design-compare.md).
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final, Literal, Protocol, Union

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from .rating import RatingMap
    from .solution import Solution
    from .sweep import SweepResult

__all__ = [
    "ANIMATION_SIZE_IN",
    "FIGURE_DPI",
    "FIGURE_SIZE_IN",
    "MAX_FRAMES",
    "RATING_PANEL_IN",
    "AnimationData",
    "PlotData",
    "Run",
    "animate",
    "plot_comparison",
    "plot_rating_map",
    "plot_solution",
    "plot_sweep",
]

#: Largest frame rate of an animation (the CLI's ``--fps`` takes its range from here).
MAX_FPS: Final[int] = 100

#: Size (width, height) in inches and resolution of the saved figures: 800 x 1000 pixels.
FIGURE_SIZE_IN: Final[tuple[float, float]] = (8.0, 10.0)
FIGURE_DPI: Final[int] = 100
#: Size of the animation's frames in inches (at :data:`FIGURE_DPI`): 640 x 360 pixels.
ANIMATION_SIZE_IN: Final[tuple[float, float]] = (6.4, 3.6)
#: Largest number of frames :func:`animate` draws when ``duration`` is not given.
MAX_FRAMES: Final[int] = 150

PathLike = Union[str, "os.PathLike[str]"]
_Vector = npt.NDArray[np.float64]

#: The four panels: y-axis label, the series' name in :class:`PlotData`, the limit marked.
_PANELS: Final[tuple[tuple[str, str, str | None], ...]] = (
    ("ball position $r$ [m]", "r", "r_max"),
    ("ball velocity $\\dot r$ [m/s]", "r_dot", None),
    ("beam angle $\\theta$ [rad]", "theta", "theta_max"),
    ("control $u$ [rad/s$^2$]", "u", "umax"),
)


class Run(Protocol):
    """A trajectory to overlay on the optimum, such as a controller's closed-loop run: any
    object with a ``name`` (the legend's label), times ``t`` (n,), states
    ``x = [r, r', theta, theta']`` (4, n) and controls ``u`` (n,)."""

    @property
    def name(self) -> str: ...
    @property
    def t(self) -> _Vector: ...
    @property
    def x(self) -> _Vector: ...
    @property
    def u(self) -> _Vector: ...


@dataclass(frozen=True)
class PlotData:
    """One trajectory as drawn, read back from the figure's lines: the legend ``label``
    (``"optimum"`` for the optimal solution), the times ``t`` (every panel's abscissa) and the
    four panels' ordinates ``r``, ``r_dot``, ``theta`` and ``u`` (ball position, ball velocity,
    beam angle, control), each an ndarray of shape (n,)."""

    label: str
    t: npt.NDArray[np.float64]
    r: npt.NDArray[np.float64]
    r_dot: npt.NDArray[np.float64]
    theta: npt.NDArray[np.float64]
    u: npt.NDArray[np.float64]


@dataclass(frozen=True)
class AnimationData:
    """The frames :func:`animate` drew: their times ``t`` (frames,), uniformly spaced from the
    first to the last time given, the states ``x`` (4, frames) at those times, the frames per
    second ``fps`` of the file written and ``beam_half_length``, half the drawn beam's length
    in the units of ``r``."""

    t: npt.NDArray[np.float64]
    x: npt.NDArray[np.float64]
    fps: int
    beam_half_length: float


def _figure(
    size_in: tuple[float, float], *, layout: Literal["constrained"] | None = "constrained"
) -> Figure:
    """A figure on its own Agg canvas (no pyplot); says how to install what is missing."""
    try:
        import PIL  # noqa: F401  (the GIF writer's)
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as error:
        raise ImportError(
            f"plotting needs matplotlib and Pillow ({error}); "
            'install them with: pip install "ballbeam-cpp[plot]"'
        ) from error

    figure = Figure(figsize=size_in, dpi=FIGURE_DPI, layout=layout)
    FigureCanvasAgg(figure)
    return figure


def _save(figure: Figure, path: PathLike) -> None:
    if Path(path).suffix.lower() != ".png":
        raise ValueError(f"figures are written as PNG: path must end in .png, got {str(path)!r}")
    figure.savefig(path, dpi=FIGURE_DPI, format="png")


def _trajectory(
    what: str, t: npt.ArrayLike, x: npt.ArrayLike, u: npt.ArrayLike | None = None
) -> tuple[_Vector, _Vector, _Vector]:
    """Check and convert a trajectory: t of shape (n,), x (4, n), u (n,) or empty if not given."""
    times = np.asarray(t, dtype=np.float64)
    states = np.asarray(x, dtype=np.float64)
    controls = np.asarray(() if u is None else u, dtype=np.float64)
    if times.ndim != 1 or times.size < 2:
        raise ValueError(f"{what}: t must have shape (n,) with n >= 2, got shape {times.shape}")
    if states.shape != (4, times.size):
        raise ValueError(
            f"{what}: x must have shape (4, n) = (4, {times.size}), got shape {states.shape}"
        )
    if u is not None and controls.shape != times.shape:
        raise ValueError(
            f"{what}: u must have shape (n,) = ({times.size},), got shape {controls.shape}"
        )
    if not np.all(np.diff(times) > 0.0):
        raise ValueError(f"{what}: t must be strictly increasing")
    return times, states, controls


# -- the four panels --------------------------------------------------------------------------


def _draw(
    axes: Sequence[Axes], label: str, t: _Vector, x: _Vector, u: _Vector, **style: Any
) -> PlotData:
    lines = [ax.plot(t, y, label=label, **style)[0] for ax, y in zip(axes, (*x[:3], u))]
    # Read the data back from the lines themselves, so a caller checks what was drawn.
    drawn = {
        name: np.asarray(line.get_ydata(), dtype=np.float64)
        for (_, name, _), line in zip(_PANELS, lines)
    }
    return PlotData(label=label, t=np.asarray(lines[0].get_xdata(), dtype=np.float64), **drawn)


def _figure_2(
    optimum: Solution,
    runs: Iterable[Run] | None,
    path: PathLike,
    title: str | None,
    heading: str,
    **style: Any,
) -> list[PlotData]:
    """Check and draw the optimum (black, in ``style``), ``runs`` and the limits; save."""
    checked = [
        (str(run.name), *_trajectory(f"run {run.name!r}", run.t, run.x, run.u))
        for run in runs or ()
    ]
    best = _trajectory("solution" if runs is None else "optimum", optimum.t, optimum.x, optimum.u)
    problem = optimum.problem
    if title is None:  # heading, T, x0, xf unless 0 and J*
        x0 = ", ".join(f"{v:g}" for v in problem.x0)
        title = f"{heading}: T = {problem.T:g} s, $x_0$ = ({x0})"
        if np.any(problem.xf != 0.0):
            title += ", $x_f$ = (" + ", ".join(f"{v:g}" for v in problem.xf) + ")"
        title += f", $J^*$ = {optimum.cost:.6g}"
    figure = _figure(FIGURE_SIZE_IN)
    axes = list(figure.subplots(len(_PANELS), 1, sharex=True, squeeze=False)[:, 0])
    for ax, (ylabel, _, limit) in zip(axes, _PANELS):
        ax.set_ylabel(ylabel)
        ax.grid(True, linewidth=0.5, alpha=0.5)
        if limit is not None and (level := getattr(problem, limit)) is not None:
            for y in (-level, level):  # over the optimum, under the runs
                ax.axhline(y, color="0.4", linestyle=":", linewidth=1.0, zorder=2.5)
    axes[-1].set_xlabel("time $t$ [s]")
    drawn = [_draw(axes, "optimum", *best, color="black", **style)]
    drawn += [_draw(axes, *run, linewidth=1.2, zorder=3) for run in checked]
    if runs is not None:
        axes[0].legend(loc="best", fontsize="small")
    figure.suptitle(title)
    _save(figure, path)
    return drawn


def plot_solution(solution: Solution, path: PathLike, *, title: str | None = None) -> PlotData:
    """Draw the paper's Figure 2 for a solution and save it as a PNG.

    Four stacked panels against time ``t`` [s]: ball position ``r`` [m], ball velocity
    ``r'`` [m/s], beam angle ``theta`` [rad] and control ``u`` [rad/s^2], on the solution's
    output grid; dotted lines mark the problem's limits, where set.

    Parameters
    ----------
    solution : Solution
        The solution to draw.
    path : str or os.PathLike
        File to write, ending in ``.png``; :data:`FIGURE_SIZE_IN` at :data:`FIGURE_DPI`.
    title : str, optional
        Figure title; by default the problem (``T``, ``x0``) and the cost ``J*``.

    Returns
    -------
    PlotData
        The drawn data, read back from the figure: ``solution.t``, ``solution.x[0:3]`` and
        ``solution.u``.

    Raises
    ------
    ImportError
        If matplotlib or Pillow is not installed.
    ValueError
        If ``path`` does not end in ``.png`` or the solution has no trajectory.
    """
    heading = "Optimal ball-and-beam trajectory"
    return _figure_2(solution, None, path, title, heading, linewidth=1.5)[0]


def plot_comparison(
    optimum: Solution, runs: Iterable[Run], path: PathLike, *, title: str | None = None
) -> list[PlotData]:
    """Draw the panels of :func:`plot_solution` with controllers' runs over the optimum.

    Parameters
    ----------
    optimum : Solution
        The optimal solution, drawn solid black and labelled ``"optimum"``.
    runs : iterable of Run
        Trajectories to overlay (e.g. closed-loop simulations), labelled by their ``name``.
    path, title
        As for :func:`plot_solution`.

    Returns
    -------
    list of PlotData
        The drawn data, the optimum first, then the runs in the order given.

    Raises
    ------
    ImportError, ValueError
        As for :func:`plot_solution`; ValueError also if a run has inconsistent shapes.
    """
    # The optimum is drawn thick and underneath, so a run that tracks it stays visible.
    heading = "Controllers against the optimum"
    return _figure_2(optimum, runs, path, title, heading, linewidth=2.5, zorder=2)


# -- animation --------------------------------------------------------------------------------


def _animation_writer(path: Path, fps: int) -> Any:
    """ffmpeg's writer, or for a GIF Pillow's, quantising frames as they are grabbed."""
    from matplotlib import animation, rcParams
    from PIL import Image

    class PaletteGifWriter(animation.PillowWriter):
        def grab_frame(self, **savefig_kwargs: Any) -> None:
            super().grab_frame(**savefig_kwargs)
            frames = getattr(self, "_frames", None)  # left alone if Pillow keeps them elsewhere
            if isinstance(frames, list) and frames and isinstance(frames[-1], Image.Image):
                frames[-1] = frames[-1].convert("RGB").quantize(64, Image.Quantize.FASTOCTREE)

    if path.suffix.lower() == ".gif":
        return PaletteGifWriter(fps=fps)
    if not animation.FFMpegWriter.isAvailable():
        ffmpeg = str(rcParams["animation.ffmpeg_path"])
        raise ValueError(
            f"writing {path.name!r} (.mp4) needs ffmpeg, which was not found "
            f"(rcParams['animation.ffmpeg_path'] = {ffmpeg!r}); write a .gif instead"
        )
    return animation.FFMpegWriter(fps=fps)


def _frames(
    source: Any, x: npt.ArrayLike | None, fps: int, duration: float | None, half: float | None
) -> AnimationData:
    """Check the arguments of :func:`animate` and resample at uniformly spaced frame times."""
    if isinstance(fps, bool) or not isinstance(fps, (int, np.integer)) or not 1 <= fps <= MAX_FPS:
        raise ValueError(f"fps must be an integer in [1, {MAX_FPS}], got {fps!r}")
    if x is None and not (hasattr(source, "t") and hasattr(source, "x")):
        raise TypeError(
            "animate needs times and states: animate(t, x, path), or a Solution or a run "
            "(with .t and .x) as the first argument and no x"
        )
    t, states, _ = _trajectory("trajectory", *((source.t, source.x) if x is None else (source, x)))
    if not np.all(np.isfinite(t)) or not np.all(np.isfinite(states)):
        raise ValueError("animate: t and x must be finite")
    if duration is None:
        count = min(MAX_FRAMES, max(2, round(float(t[-1] - t[0]) * fps) + 1))
    elif math.isfinite(duration) and duration > 0.0:
        count = max(2, round(duration * fps))
    else:
        raise ValueError(f"duration must be a finite number > 0, got {duration!r}")
    times = np.linspace(t[0], t[-1], count)  # ends at t[-1] exactly, in the dense output's domain
    if x is None and callable(source):  # a Solution: the state part of its dense output
        frames = np.asarray(source(times), dtype=np.float64)[:4]
    else:
        frames = np.vstack([np.interp(times, t, row) for row in states])
    if half is None:
        half = 1.1 * float(np.max(np.abs(frames[0]))) or 1.0
    elif not (math.isfinite(half) and half > 0.0):
        raise ValueError(f"beam_half_length must be a finite number > 0, got {half!r}")
    return AnimationData(t=times, x=frames, fps=int(fps), beam_half_length=float(half))


def animate(
    t: Any,
    x: npt.ArrayLike | None = None,
    path: PathLike | None = None,
    *,
    beam_half_length: float | None = None,
    fps: int = 30,
    duration: float | None = None,
) -> AnimationData:
    """Animate the beam tilting (``theta = x3``) and the ball rolling along it (``r = x1``).

    Parameters
    ----------
    t : array_like of shape (n,), or Solution, or Run
        Times of the trajectory; or, with ``x`` omitted, a :class:`~ballbeam_cpp.Solution`
        (resampled through its dense output) or any object with ``t`` and ``x`` (resampled
        by linear interpolation).
    x : array_like, shape (4, n), optional
        States at the times ``t``.
    path : str or os.PathLike
        File to write: ``.gif`` or ``.mp4`` (needs ffmpeg), frames of
        :data:`ANIMATION_SIZE_IN` at :data:`FIGURE_DPI`.
    beam_half_length : float, optional
        Half the drawn beam's length; by default 1.1 times the largest ``|r|``.
    fps : int, default 30
        Frames per second, in [1, 100].
    duration : float, optional
        Length in seconds (``round(duration * fps)`` frames, at least 2); by default real
        time, but at most :data:`MAX_FRAMES` frames.

    Returns
    -------
    AnimationData
        The frames' times and states.

    Raises
    ------
    ValueError
        If ``path`` ends in neither ``.gif`` nor ``.mp4``, if it ends in ``.mp4`` and ffmpeg
        is not found, or if the arguments are out of range.
    TypeError
        If ``path`` is missing, or ``x`` is omitted and ``t`` has no ``t`` and ``x``.
    ImportError
        If matplotlib or Pillow is not installed.
    """
    if path is None:
        raise TypeError("animate() missing the output path")
    target = Path(path)
    if target.suffix.lower() not in (".gif", ".mp4"):
        raise ValueError(
            f"cannot write an animation to {str(path)!r}: the suffix must be .gif or .mp4 "
            f"(.mp4 needs ffmpeg), got {target.suffix or 'none'!r}"
        )
    data = _frames(t, x, fps, duration, beam_half_length)
    _draw_frames(target, data)
    return data


def _draw_frames(target: Path, data: AnimationData) -> None:
    from matplotlib.patches import Circle

    figure = _figure(ANIMATION_SIZE_IN, layout=None)
    writer = _animation_writer(target, data.fps)
    times, frames, half = data.t, data.x, data.beam_half_length
    radius = 0.05 * half
    reach = 1.05 * (max(half, float(np.max(np.abs(frames[0])))) + 2.0 * radius)
    # Limits in the axes' own width:height ratio, so equal scales need no adjustment.
    width, height = ANIMATION_SIZE_IN
    ylim = (-reach * height / width, reach * height / width)
    ax = figure.add_axes((0.02, 0.02, 0.96, 0.96), xlim=(-reach, reach), ylim=ylim, aspect="equal")
    ax.set_axis_off()
    ax.plot([0.0], [0.0], marker="^", markersize=12, color="0.3", zorder=1)  # the pivot
    (beam,) = ax.plot([], [], color="0.2", linewidth=4.0, solid_capstyle="round", zorder=2)
    ball = Circle((0.0, 0.0), radius, color="tab:red", zorder=3)
    ax.add_patch(ball)
    # Enough decimals that consecutive frames' clocks differ (docs/design-compare.md).
    step = float(times[1] - times[0])
    decimals = max(2, math.ceil(-math.log10(step)) + 1) if step < 1.0 else 2
    clock = ax.text(0.02, 0.95, "", transform=ax.transAxes, va="top", family="monospace")

    with writer.saving(figure, str(target), dpi=FIGURE_DPI):
        for time, (r, _, theta, _) in zip(times, frames.T):
            cos, sin = math.cos(theta), math.sin(theta)
            beam.set_data([-half * cos, half * cos], [-half * sin, half * sin])
            ball.center = (r * cos - radius * sin, r * sin + radius * cos)
            clock.set_text(f"t = {time:.{decimals}f} s   r = {r:+.3f} m   theta = {theta:+.3f} rad")
            writer.grab_frame()


# -- sweeps -----------------------------------------------------------------------------------

#: Size of a sweep figure in inches (at :data:`FIGURE_DPI`): 800 x 600 pixels.
SWEEP_SIZE_IN: Final[tuple[float, float]] = (8.0, 6.0)
#: Axis labels of the sweep parameters that have a physical name.
_SWEEP_LABELS: Final[dict[str, str]] = {
    "T": "horizon $T$ [s]",
    "x0_1": "initial ball position $r(0)$ [m]",
    "x0_2": "initial ball velocity $r'(0)$ [m/s]",
    "x0_3": r"initial beam angle $\theta(0)$ [rad]",
    "x0_4": r"initial beam rate $\theta'(0)$ [rad/s]",
    "umax": "control limit $u_{max}$",
    "theta_max": r"angle limit $\theta_{max}$ [rad]",
    "r_max": "position limit $r_{max}$ [m]",
}


def plot_sweep(result: SweepResult, path: PathLike) -> None:
    """Draw the optimal cost ``J*`` over a sweep's grid and save it as a PNG.

    Over one varied parameter (with more than one value) a line; over two, a heat map
    (the first parameter on the vertical axis). Points that failed are left blank in the
    line and grey in the heat map, and counted in the title.

    Parameters
    ----------
    result : SweepResult
        A complete sweep (from :func:`ballbeam_cpp.run_sweep`).
    path : str or path-like
        The PNG file.

    Raises
    ------
    ValueError
        If the sweep is not complete or does not vary one or two parameters.
    """
    names = _varied(result.axes, "plot_sweep draws J*")
    cost = np.ma.masked_array(result.grid("cost"), ~result.grid("converged")).squeeze()
    # On the y axis J* over one parameter, the first parameter over two.
    ylabel, xlabel = ["optimal cost $J^*$", *(_SWEEP_LABELS.get(name, name) for name in names)][-2:]
    failures = f" ({result.failed} failed)" if result.failed else ""
    figure = _figure(SWEEP_SIZE_IN)
    title = f"$J^*$ over {len(result)} points{failures}"
    axes = figure.add_subplot(xlabel=xlabel, ylabel=ylabel, title=title)
    if len(names) == 1:
        axes.plot(result.axes[names[0]], cost, marker=".", color="C0")
        axes.grid(True, alpha=0.3)
    else:
        from matplotlib import colormaps

        colours = colormaps["viridis"].with_extremes(bad="0.7")  # failed points grey
        x, y = result.axes[names[1]], result.axes[names[0]]
        mesh = axes.pcolormesh(x, y, cost, shading="nearest", cmap=colours)
        figure.colorbar(mesh, ax=axes, label="optimal cost $J^*$")
    _save(figure, path)


# -- rating maps ------------------------------------------------------------------------------

#: Size of one controller's panel of a rating map in inches (at :data:`FIGURE_DPI`).
RATING_PANEL_IN: Final[tuple[float, float]] = (4.0, 3.2)
#: Most panels in a row of a rating map's figure.
_RATING_COLUMNS: Final[int] = 3


def _varied(axes: dict[str, _Vector], what: str) -> list[str]:
    """The parameters with more than one value, one or two of them, or a ValueError."""
    names = [name for name, values in axes.items() if values.size > 1]
    if not 1 <= len(names) <= 2:
        raise ValueError(
            f"{what} over one or two varied parameters with more than one value, got {len(names)}"
        )
    return names


def plot_rating_map(result: RatingMap, path: PathLike) -> None:
    """Draw each controller's ratio ``J / J*`` over a rating map's grid and save it as a PNG.

    Over two varied parameters, one heat map per controller (the first parameter on the
    vertical axis) on one logarithmic colour scale for all: the region where each controller
    works, and how well. Where a controller diverged the cell is grey with a cross; where the
    optimum failed it is blank. Over one varied parameter, one line per controller on a
    logarithmic axis, its divergences crosses along the top.

    Parameters
    ----------
    result : RatingMap
        A complete rating map (from :func:`ballbeam_cpp.rate_controllers`).
    path : str or path-like
        The PNG file.

    Raises
    ------
    ValueError
        If the map is not complete or does not vary one or two parameters.
    """
    names = _varied(result.axes, "plot_rating_map draws J/J*")
    drawn: _Drawn = {}
    for name in result.controllers:
        ratio = result.grid("ratio", name).squeeze()
        shown = np.where(np.isfinite(ratio) & (ratio > 0.0), ratio, np.nan)
        drawn[name] = (shown, result.grid("diverged", name).squeeze())
    draw = _rating_lines if len(names) == 1 else _rating_panels
    _save(draw(result, names, drawn), path)


#: Each controller's ``J / J*`` (NaN where a log scale shows nothing) and divergences.
_Drawn = dict[str, tuple[_Vector, npt.NDArray[np.bool_]]]


def _rating_lines(result: RatingMap, names: list[str], drawn: _Drawn) -> Figure:
    """One line of ``J / J*`` per controller over the one varied parameter, divergences
    crossed along the top."""
    figure = _figure(SWEEP_SIZE_IN)
    xlabel = _SWEEP_LABELS.get(names[0], names[0])
    axes = figure.add_subplot(xlabel=xlabel, ylabel="$J / J^*$", yscale="log")
    axes.set_title(f"$J / J^*$ over {result.points} points (x: diverged)")
    x = result.axes[names[0]]
    for k, (name, (ratio, diverged)) in enumerate(drawn.items()):
        axes.plot(x, ratio, ".-", color=f"C{k}", label=name)
        top = axes.get_xaxis_transform()  # x in data, y in axes coordinates
        marks = np.ones(np.count_nonzero(diverged))
        axes.plot(x[diverged], marks, "x", color=f"C{k}", transform=top, clip_on=False)
    axes.grid(True, alpha=0.3)
    axes.legend()
    return figure


def _rating_panels(result: RatingMap, names: list[str], drawn: _Drawn) -> Figure:
    """One heat map of ``J / J*`` per controller on one log colour scale, the diverged cells
    grey with a cross."""
    from matplotlib import colormaps
    from matplotlib.colors import ListedColormap, LogNorm

    shown = np.concatenate([ratio.ravel() for ratio, _ in drawn.values()])
    shown = shown[np.isfinite(shown)]
    low = float(shown.min()) if shown.size else 1.0
    high = max(float(shown.max()) if shown.size else 1.0, 1.01 * low)  # a range, not a point
    norm = LogNorm(low, high)
    columns = min(len(drawn), _RATING_COLUMNS)
    rows = math.ceil(len(drawn) / columns)
    figure = _figure((RATING_PANEL_IN[0] * columns + 1.0, RATING_PANEL_IN[1] * rows))
    colours = colormaps["viridis"].with_extremes(bad=(1.0, 1.0, 1.0, 0.0))  # failed: blank
    x, y = result.axes[names[1]], result.axes[names[0]]
    ylabel, xlabel = (_SWEEP_LABELS.get(name, name) for name in names)
    panels = []
    for k, (name, (ratio, diverged)) in enumerate(drawn.items()):
        axes = figure.add_subplot(rows, columns, k + 1, xlabel=xlabel, ylabel=ylabel)
        axes.set_title(f"{name}: diverged at {100.0 * result.diverged_share(name):.3g} %")
        shown_ratio = np.ma.masked_invalid(ratio)
        mesh = axes.pcolormesh(x, y, shown_ratio, shading="nearest", cmap=colours, norm=norm)
        out = np.ma.masked_array(np.zeros(diverged.shape), ~diverged)
        axes.pcolormesh(x, y, out, shading="nearest", cmap=ListedColormap(["0.6"]))
        y_out, x_out = np.nonzero(diverged)
        axes.plot(x[x_out], y[y_out], "x", color="k", markersize=4)
        panels.append(axes)
    colorbar = figure.colorbar(mesh, ax=panels, label="$J / J^*$ (log scale)")
    # Six labelled ticks, evenly spaced on the log scale: its own minor labels crowd a range
    # of less than a decade.
    ticks = np.geomspace(low, high, 6).tolist()
    colorbar.set_ticks(ticks, labels=[f"{tick:.3g}" for tick in ticks])
    colorbar.minorticks_off()
    return figure
