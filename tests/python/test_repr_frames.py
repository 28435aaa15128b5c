"""Results in notebooks and dataframes: the HTML and text views of Solution, ComparisonReport
and SweepResult, their pandas DataFrames, a sweep's xarray Dataset and the optional extras."""

from __future__ import annotations

import base64
import importlib.util
import sys
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import ballbeam_cpp
from ballbeam_cpp import Problem, Solution, compare, controllers, read_sweep, run_sweep, solve
from ballbeam_cpp.compare import CSV_COLUMNS
from ballbeam_cpp.io import CSV_HEADER
from ballbeam_cpp.plot import plot_sweep
from ballbeam_cpp.sweep import COLUMNS

#: pandas and xarray are optional (the [data] extra, in [test]: tools/setup.sh installs them).
NEEDS_PANDAS = pytest.mark.skipif(
    importlib.util.find_spec("pandas") is None, reason='needs pip install ".[pandas]"'
)
NEEDS_XARRAY = pytest.mark.skipif(
    importlib.util.find_spec("xarray") is None, reason='needs pip install ".[xarray]"'
)

#: Elements that have no end tag.
VOID = {"img", "br"}
PNG = b"\x89PNG\r\n\x1a\n"
#: A controller's name that is markup, to be shown as text.
MARKUP = "<script>alert('x')</script> & co"

#: Sweeps over one and two parameters, and over all four weights at once ("Q").
GRIDS = {
    "one": {"x0_1": (1.0, 2.0, 3.0)},
    "two": {"x0_1": (1.0, 2.0, 3.0), "x0_3": (-0.1, 0.1)},
    "weights": {"Q": (1.0, 2.0)},
}


class Markup(HTMLParser):
    """The tags, text and images of an HTML fragment, checked to be well-formed."""

    def __init__(self, text: str) -> None:
        super().__init__()
        self.open: list[str] = []
        self.tags: list[str] = []
        self.images: list[dict[str, str | None]] = []
        self.cells: list[str] = []
        self.text = ""
        self.feed(text)
        self.close()
        assert not self.open, f"unclosed tags {self.open}"

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.tags.append(tag)
        if tag == "img":
            self.images.append(dict(attrs))
        elif tag not in VOID:
            self.open.append(tag)
        if tag in ("td", "th"):
            self.cells.append("")

    def handle_endtag(self, tag: str) -> None:
        assert tag not in VOID, f"</{tag}>"
        assert self.open and self.open[-1] == tag, f"</{tag}> closes {self.open}"
        self.open.pop()

    def handle_data(self, data: str) -> None:
        self.text += data
        if self.open and self.open[-1] in ("td", "th"):
            self.cells[-1] += data


def _png(markup: Markup) -> bytes:
    (image,) = markup.images
    source = str(image["src"])
    prefix = "data:image/png;base64,"
    assert source.startswith(prefix)
    return base64.b64decode(source[len(prefix) :], validate=True)


def _hide(monkeypatch: pytest.MonkeyPatch, module: str) -> None:
    """Make ``module`` and its submodules fail to import, as if not installed."""
    for name in [name for name in sys.modules if name.startswith(f"{module}.")]:
        monkeypatch.setitem(sys.modules, name, None)
    monkeypatch.setitem(sys.modules, module, None)


def _same(values: Any, expected: Any) -> None:
    """Equal bit for bit (numbers), or element by element (strings)."""
    values, expected = np.asarray(values), np.asarray(expected)
    assert values.shape == expected.shape
    if expected.dtype.kind in "US":
        assert values.tolist() == expected.tolist()
    else:
        assert values.dtype == expected.dtype
        assert np.ascontiguousarray(values).tobytes() == np.ascontiguousarray(expected).tobytes()


@pytest.fixture(scope="module", params=["shooting", "collocation", "hybrid"])
def solution(request: pytest.FixtureRequest) -> Solution:
    return solve(Problem(), method=request.param)


@pytest.fixture(scope="module")
def report() -> ballbeam_cpp.ComparisonReport:
    problem = Problem()
    lqr = controllers.lqr(problem)
    # Unstable (wrong sign on r): it diverges at t = 2.06 (test_compare.py).
    return compare(problem, {"lqr": lqr, MARKUP: controllers.linear((1.0, 2.0, 3.0, 4.0))})


@pytest.fixture(scope="module", params=list(GRIDS))
def sweep(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> tuple[ballbeam_cpp.SweepResult, Path]:
    path = tmp_path_factory.mktemp("sweep") / "sweep.npz"
    return run_sweep(Problem(), GRIDS[request.param], path, workers=1, progress=False), path


# -- HTML and text -------------------------------------------------------------------------


def test_solution_html_has_the_key_numbers_and_the_trajectory(solution: Solution) -> None:
    markup = Markup(solution._repr_html_())
    for shown in (solution.method, "converged", f"{solution.cost:.13g}", solution.message):
        assert shown in markup.text
    assert f"{solution.iterations}" in markup.cells
    assert [f"{value:.10g}" for value in solution.z0] == markup.cells[-8:]
    assert markup.cells[-16:-8] == CSV_HEADER.split(",")[1:9]  # z0 headed as to_pandas
    diagnostics = ["segments", "boundary_residual"] if solution.segments is not None else []
    diagnostics += ["intervals", "max_defect"] if solution.intervals is not None else []
    assert diagnostics and set(diagnostics) <= set(markup.cells)
    assert _png(markup).startswith(PNG)
    assert repr(solution).startswith("Solution(method=")  # the text view is unchanged


def test_html_without_matplotlib_has_no_figure(
    monkeypatch: pytest.MonkeyPatch, report: ballbeam_cpp.ComparisonReport
) -> None:
    _hide(monkeypatch, "matplotlib")
    for result in (report.optimum, report):
        markup = Markup(result._repr_html_())
        assert not markup.images
        assert f"{report.optimal_cost:.13g}" in markup.cells


def test_failed_solution_shows_its_status_without_a_figure() -> None:
    failed = solve(Problem(), max_iter=1, continuation=False, segments=4)
    assert failed.status == "max_iterations" and failed.t.size == 0
    markup = Markup(failed._repr_html_())
    assert "max_iterations" in markup.text and "nan" in markup.cells
    assert failed.message in markup.cells
    assert not markup.images


def test_report_html_escapes_names_and_shows_every_run(
    report: ballbeam_cpp.ComparisonReport,
) -> None:
    markup = Markup(report._repr_html_())
    assert "script" not in markup.tags
    assert MARKUP in markup.cells
    assert "2 controllers, 1 diverged, 0 broke limits" in markup.text
    header = markup.cells.index("name")
    assert markup.cells[header : header + len(CSV_COLUMNS)] == list(CSV_COLUMNS)
    for run in report.runs:
        assert f"{run.cost:.6g}" in markup.cells
    assert _png(markup).startswith(PNG)


def test_report_text_is_a_table(report: ballbeam_cpp.ComparisonReport) -> None:
    class Printer:  # IPython's pretty printer, as far as _repr_pretty_ uses it
        printed = ""

        def text(self, value: str) -> None:
            self.printed += value

    printer = Printer()
    report._repr_pretty_(printer, False)
    assert printer.printed == str(report)
    lines = str(report).splitlines()
    assert lines[0] == "ComparisonReport: 2 controllers, 1 diverged, 0 broke limits"
    (row,) = [line for line in lines if line.startswith(MARKUP)]
    assert row.split()[-1] == f"{report[MARKUP].diverged_at:.6g}"


def test_sweep_html_and_text(sweep: tuple[ballbeam_cpp.SweepResult, Path]) -> None:
    result = sweep[0]
    markup = Markup(result._repr_html_())
    assert f"{len(result)} points, 0 failed" in markup.text
    assert " x ".join(map(str, result.shape)) in markup.cells
    for name, values in result.axes.items():
        assert name in markup.cells and f"{values[-1]:.6g}" in markup.cells
    assert not markup.images
    assert str(result).startswith(f"SweepResult: {len(result)} points, 0 failed\n")
    shape = dict(zip(result.varied, result.shape))
    assert repr(result) == f"SweepResult(points={len(result)}, varied={shape!r}, failed=0)"


# -- pandas --------------------------------------------------------------------------------


@NEEDS_PANDAS
def test_solution_to_pandas_round_trips(solution: Solution) -> None:
    frame = solution.to_pandas()
    assert frame.index.name == "t"
    assert list(frame.columns) == [*CSV_HEADER.split(",")[1:], "H"]
    _same(frame.index.to_numpy(), solution.t)
    for i in range(4):
        _same(frame[f"x{i + 1}"].to_numpy(), solution.x[i])
        _same(frame[f"lambda{i + 1}"].to_numpy(), solution.costate[i])
    _same(frame["u"].to_numpy(), solution.u)
    _same(frame["H"].to_numpy(), solution.hamiltonian)
    frame.iloc[0, 0] = -1.0  # a copy: the solution's arrays are untouched
    assert solution.x[0, 0] == 2.0


@NEEDS_PANDAS
def test_report_to_pandas_round_trips(report: ballbeam_cpp.ComparisonReport) -> None:
    frame = report.to_pandas()
    assert frame.index.name == "name"
    assert list(frame.index) == ["lqr", MARKUP]
    for name in ("cost", "ratio", "terminal_error", "peak_u", "peak_theta", "peak_r"):
        _same(frame[name].to_numpy(), [getattr(run, name) for run in report.runs])
    assert list(frame["diverged"]) == [False, True]
    _same(frame["diverged_at"].to_numpy(), [np.nan, report[MARKUP].diverged_at])
    assert list(frame["status"]) == [run.status for run in report.runs]
    assert list(frame["violations"]) == [(), ()]


@NEEDS_PANDAS
def test_sweep_to_pandas_round_trips(sweep: tuple[ballbeam_cpp.SweepResult, Path]) -> None:
    result = sweep[0]
    frame = result.to_pandas()
    assert frame.index.name == "index"
    assert list(frame.columns) == [name for name, _ in COLUMNS if name != "index"]
    _same(frame.index.to_numpy(), result["index"])
    for name in frame.columns:
        _same(frame[name].to_numpy(), result[name])


# -- xarray --------------------------------------------------------------------------------


@NEEDS_XARRAY
def test_sweep_to_xarray_round_trips(sweep: tuple[ballbeam_cpp.SweepResult, Path]) -> None:
    result = sweep[0]
    dataset = result.to_xarray()
    assert tuple(dataset.sizes) == result.varied
    assert tuple(dataset.sizes.values()) == result.shape
    for name, values in result.axes.items():
        _same(dataset[name].to_numpy(), values)
    assert set(dataset.data_vars) == {name for name, _ in COLUMNS} - set(result.varied)
    for name, _ in COLUMNS:
        variable = dataset[name].broadcast_like(dataset["cost"])  # a coordinate: its grid
        _same(variable.transpose(*result.varied).to_numpy().ravel(), result[name])
    for name in dataset.data_vars:  # grid() (superseded) arranges the same values
        _same(dataset[name].to_numpy(), result.grid(str(name)))
    # C order: the last varied parameter fastest, as the table's index says.
    _same(dataset["index"].to_numpy().ravel(), np.arange(len(result)))


@NEEDS_XARRAY
def test_sweep_read_back_has_the_same_dataset(
    sweep: tuple[ballbeam_cpp.SweepResult, Path],
) -> None:
    result, path = sweep
    assert read_sweep(path).to_xarray().identical(result.to_xarray())


@NEEDS_XARRAY
def test_to_xarray_needs_the_axes_of_a_complete_sweep(tmp_path: Path) -> None:
    path = tmp_path / "sweep.csv"
    full = run_sweep(Problem(), GRIDS["one"], path, workers=1, progress=False)
    with pytest.raises(ValueError, match=r"to_xarray\(\) needs .*\(a CSV table read back has"):
        read_sweep(path).to_xarray()
    partial = ballbeam_cpp.SweepResult({k: v[:2] for k, v in full.columns.items()}, full.axes)
    with pytest.raises(ValueError, match=r"to_xarray\(\) needs the table of a complete sweep"):
        partial.to_xarray()
    with pytest.raises(ValueError, match=r"grid\(\) needs the table of a complete sweep"):
        read_sweep(path).grid("cost")


# -- the optional extras -------------------------------------------------------------------


@pytest.mark.parametrize(
    ("module", "call"),
    [
        ("pandas", lambda s, r, w: s.to_pandas()),
        ("pandas", lambda s, r, w: r.to_pandas()),
        ("pandas", lambda s, r, w: w[0].to_pandas()),
        ("xarray", lambda s, r, w: w[0].to_xarray()),
    ],
)
def test_a_missing_extra_says_how_to_install_it(
    monkeypatch: pytest.MonkeyPatch,
    report: ballbeam_cpp.ComparisonReport,
    sweep: tuple[ballbeam_cpp.SweepResult, Path],
    module: str,
    call: Any,
) -> None:
    _hide(monkeypatch, module)
    with pytest.raises(
        ImportError, match=rf'needs {module} .*pip install "ballbeam-cpp\[{module}\]"'
    ):
        call(report.optimum, report, sweep)


def test_plot_sweep_needs_no_xarray(
    monkeypatch: pytest.MonkeyPatch, sweep: tuple[ballbeam_cpp.SweepResult, Path], tmp_path: Path
) -> None:
    _hide(monkeypatch, "xarray")
    plot_sweep(sweep[0], tmp_path / "sweep.png")
    assert (tmp_path / "sweep.png").read_bytes().startswith(PNG)


def test_the_extras_named_in_messages_exist() -> None:
    tomllib = pytest.importorskip("tomllib")
    pyproject = Path(__file__).parents[2] / "pyproject.toml"
    extras = tomllib.loads(pyproject.read_text(encoding="utf-8"))["project"][
        "optional-dependencies"
    ]
    assert extras["data"] == extras["pandas"] + extras["xarray"]
    assert set(extras["data"]) <= set(extras["test"])  # CI runs these tests
