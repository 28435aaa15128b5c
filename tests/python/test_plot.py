"""Tests of the figures and the animation (ballbeam_cpp.plot, the extra ballbeam-cpp[plot]).

Each figure is checked as a file (a valid image of the documented pixel size) and as data:
the arrays read back from the figure's lines equal the solution's exactly (plotting copies
the values, it does not compute with them, so equality is exact).
"""

from __future__ import annotations

import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest

import ballbeam_cpp as bb
from ballbeam_cpp import plot

pytest.importorskip("matplotlib")
Image = pytest.importorskip("PIL.Image")

#: Pixel size (width, height) of the figures and of the animation's frames.
FIGURE_PX = (800, 1000)
FRAME_PX = (640, 360)


@pytest.fixture(scope="module")
def paper() -> bb.Solution:
    return bb.solve()


@dataclass(frozen=True)
class FakeRun:
    """A closed-loop run as plot_comparison sees it (any object with these attributes)."""

    name: str
    t: npt.NDArray[np.float64]
    x: npt.NDArray[np.float64]
    u: npt.NDArray[np.float64]


def _image(path: Path, fmt: str) -> tuple[tuple[int, int], int]:
    """Verify the file is a well-formed image of format ``fmt``; return its size and frames."""
    with Image.open(path) as image:
        image.verify()
    with Image.open(path) as image:
        assert image.format == fmt
        size, frames = image.size, getattr(image, "n_frames", 1)
        image.seek(frames - 1)
        image.load()  # decodes the last frame: the file is complete
    return size, frames


def _assert_plotted(data: plot.PlotData, t, x, u, label: str) -> None:
    assert data.label == label
    np.testing.assert_array_equal(data.t, t)
    np.testing.assert_array_equal(data.r, x[0])
    np.testing.assert_array_equal(data.r_dot, x[1])
    np.testing.assert_array_equal(data.theta, x[2])
    np.testing.assert_array_equal(data.u, u)


# -- packaging --------------------------------------------------------------------------------


def test_importing_the_package_does_not_import_matplotlib() -> None:
    code = (
        "import sys, ballbeam_cpp, ballbeam_cpp.plot; "
        "sys.exit('matplotlib' in sys.modules or 'PIL' in sys.modules)"
    )
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


def test_missing_matplotlib_says_how_to_install_it(
    paper: bb.Solution, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Hide matplotlib and every submodule an earlier test imported, so the result does not
    # depend on the order the tests run in.
    for name in [n for n in sys.modules if n == "matplotlib" or n.startswith("matplotlib.")]:
        monkeypatch.setitem(sys.modules, name, None)
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    with pytest.raises(ImportError, match=r"ballbeam-cpp\[plot\]"):
        plot.plot_solution(paper, tmp_path / "figure.png")
    assert not (tmp_path / "figure.png").exists()


# -- plot_solution ----------------------------------------------------------------------------


def test_plot_solution_writes_figure_2(paper: bb.Solution, tmp_path: Path) -> None:
    path = tmp_path / "figure2.png"
    data = plot.plot_solution(paper, path)
    assert _image(path, "PNG") == (FIGURE_PX, 1)
    _assert_plotted(data, paper.t, paper.x, paper.u, "optimum")


def test_plot_solution_accepts_a_title_and_a_str_path(paper: bb.Solution, tmp_path: Path) -> None:
    path = tmp_path / "titled.png"
    plot.plot_solution(paper, str(path), title="the paper's Figure 2")
    assert _image(path, "PNG") == (FIGURE_PX, 1)


def test_plot_solution_draws_the_limits_of_a_limited_problem(tmp_path: Path) -> None:
    limited = bb.solve(bb.Problem(umax=1.5, theta_max=0.1), method="collocation")
    path = tmp_path / "limited.png"
    data = plot.plot_solution(limited, path)
    assert _image(path, "PNG") == (FIGURE_PX, 1)
    _assert_plotted(data, limited.t, limited.x, limited.u, "optimum")


def test_plot_solution_refuses_other_formats(paper: bb.Solution, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"must end in \.png"):
        plot.plot_solution(paper, tmp_path / "figure.pdf")
    assert not (tmp_path / "figure.pdf").exists()


# -- plot_comparison --------------------------------------------------------------------------


def test_plot_comparison_overlays_each_run_on_the_optimum(
    paper: bb.Solution, tmp_path: Path
) -> None:
    # Two runs on grids of their own (one coarser than the optimum's), as closed loops have.
    scaled = FakeRun("scaled", paper.t, 1.1 * paper.x, 0.9 * paper.u)
    coarse = FakeRun("coarse", paper.t[::7], paper.x[:, ::7], paper.u[::7])
    path = tmp_path / "comparison.png"
    drawn = plot.plot_comparison(paper, [scaled, coarse], path)
    assert _image(path, "PNG") == (FIGURE_PX, 1)
    assert [d.label for d in drawn] == ["optimum", "scaled", "coarse"]
    _assert_plotted(drawn[0], paper.t, paper.x, paper.u, "optimum")
    for data, run in zip(drawn[1:], (scaled, coarse)):
        _assert_plotted(data, run.t, run.x, run.u, run.name)


def test_plot_comparison_with_no_runs_is_the_optimum_alone(
    paper: bb.Solution, tmp_path: Path
) -> None:
    drawn = plot.plot_comparison(paper, [], tmp_path / "alone.png")
    assert [d.label for d in drawn] == ["optimum"]
    assert _image(tmp_path / "alone.png", "PNG") == (FIGURE_PX, 1)


def test_plot_comparison_rejects_a_malformed_run(paper: bb.Solution, tmp_path: Path) -> None:
    bad = FakeRun("bad", paper.t, paper.x[:3], paper.u)
    with pytest.raises(ValueError, match=r"run 'bad': x must have shape \(4, n\)"):
        plot.plot_comparison(paper, [bad], tmp_path / "bad.png")
    assert not (tmp_path / "bad.png").exists()


# -- animate ----------------------------------------------------------------------------------


def test_animate_a_solution_writes_a_gif(paper: bb.Solution, tmp_path: Path) -> None:
    path = tmp_path / "ball.gif"
    frames = plot.animate(paper, path=path)
    # Real time at 30 fps would be 6 * 30 + 1 = 181 frames: capped at MAX_FRAMES.
    assert frames.t.size == plot.MAX_FRAMES == 150
    assert _image(path, "GIF") == (FRAME_PX, plot.MAX_FRAMES)
    np.testing.assert_allclose(np.diff(frames.t), paper.problem.T / 149, rtol=1e-12)
    assert frames.t[0] == 0.0
    assert frames.t[-1] == paper.problem.T
    # The frames are the solution's dense output at the frame times.
    np.testing.assert_array_equal(frames.x, paper(frames.t)[:4])
    assert frames.beam_half_length == pytest.approx(1.1 * 2.0)


def test_animate_raw_arrays_for_a_given_duration(paper: bb.Solution, tmp_path: Path) -> None:
    path = tmp_path / "short.gif"
    frames = plot.animate(paper.t, paper.x, path, fps=10, duration=2.0, beam_half_length=3.0)
    assert frames.t.size == 20
    assert frames.fps == 10
    assert frames.beam_half_length == 3.0
    assert _image(path, "GIF") == (FRAME_PX, 20)
    # Raw arrays are resampled by linear interpolation, exact at the ends.
    np.testing.assert_array_equal(frames.x[:, 0], paper.x[:, 0])
    np.testing.assert_array_equal(frames.x[:, -1], paper.x[:, -1])
    expected = np.vstack([np.interp(frames.t, paper.t, row) for row in paper.x])
    np.testing.assert_array_equal(frames.x, expected)


def test_animate_a_run(paper: bb.Solution, tmp_path: Path) -> None:
    run = FakeRun("lqr", paper.t, paper.x, paper.u)
    frames = plot.animate(run, path=tmp_path / "run.gif", fps=5)
    assert frames.t.size == 31  # real time: 6 s at 5 fps, both ends included
    assert _image(tmp_path / "run.gif", "GIF") == (FRAME_PX, 31)


@pytest.mark.parametrize("name", ["ball.avi", "ball.png", "ball"])
def test_animate_refuses_an_unknown_suffix(paper: bb.Solution, tmp_path: Path, name: str) -> None:
    with pytest.raises(ValueError, match=r"suffix must be \.gif or \.mp4"):
        plot.animate(paper, path=tmp_path / name)
    assert not (tmp_path / name).exists()


def test_animate_mp4_needs_ffmpeg(paper: bb.Solution, tmp_path: Path) -> None:
    from matplotlib import animation

    path = tmp_path / "ball.mp4"
    if animation.FFMpegWriter.isAvailable():
        frames = plot.animate(paper, path=path, fps=10, duration=1.0)
        assert frames.t.size == 10
        assert path.stat().st_size > 0
    else:
        with pytest.raises(ValueError, match=r"needs ffmpeg"):
            plot.animate(paper, path=path)
        assert not path.exists()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"fps": 0}, "fps must be an integer"),
        ({"fps": 2.5}, "fps must be an integer"),
        ({"duration": -1.0}, "duration must be a finite number > 0"),
        ({"beam_half_length": 0.0}, "beam_half_length must be a finite number > 0"),
    ],
)
def test_animate_rejects_bad_options(
    paper: bb.Solution, tmp_path: Path, kwargs: dict[str, float], message: str
) -> None:
    with pytest.raises(ValueError, match=message):
        plot.animate(paper, path=tmp_path / "bad.gif", **kwargs)


def test_animate_rejects_mismatched_arrays(paper: bb.Solution, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"x must have shape \(4, n\)"):
        plot.animate(paper.t, paper.x[:, :-1], tmp_path / "bad.gif")


# -- the CLI's figures --------------------------------------------------------------------


def test_cli_solve_plot_writes_the_figure(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from ballbeam_cpp.cli import main

    path = tmp_path / "figure2.png"
    assert main(["solve", "--plot", str(path)]) == 0
    capsys.readouterr()
    with Image.open(path) as image:
        assert image.format == "PNG"
        assert image.size == (800, 1000)


def test_cli_compare_plot_and_animate(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from ballbeam_cpp.cli import main

    figure = tmp_path / "compare.png"
    assert main(["compare", "--controller", "lqr", "--plot", str(figure)]) == 0
    gif = tmp_path / "beam.gif"
    assert main(["animate", "--output", str(gif), "--fps", "5"]) == 0
    capsys.readouterr()
    with Image.open(figure) as image:
        assert image.size == (800, 1000)
    with Image.open(gif) as image:
        # 6 s at 5 frames per second, in real time (plus the first frame).
        assert image.n_frames in (30, 31)


def test_cli_plot_bad_suffix_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from ballbeam_cpp.cli import main

    assert main(["solve", "--plot", str(tmp_path / "figure.jpg")]) == 2
    assert "plot must be a file name ending in .png" in capsys.readouterr().err
    assert main(["animate", "--output", str(tmp_path / "beam.avi")]) == 2
    assert ".gif or .mp4" in capsys.readouterr().err
