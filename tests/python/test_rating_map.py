"""Rating maps: controllers rated against the optimum over a grid (``rate_controllers``,
``ballbeam-cpp compare --vary``): the table, its reproducibility, resume, the CLI and the
figure."""

from __future__ import annotations

import importlib.util
import itertools
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from paper import interrupt_after, same_columns

import ballbeam_cpp
from ballbeam_cpp import Problem, RatingMap, controllers, rate_controllers, read_rating_map
from ballbeam_cpp import plot as plot_module
from ballbeam_cpp.cli import main
from ballbeam_cpp.rating import MAP_COLUMNS

#: A 3 x 3 grid of initial states around the paper's, away from x0 = xf (where J* = 0).
VARY = {"x0_1": (1.0, 2.0, 3.0), "x0_3": (-0.2, 0.0, 0.2)}
CHUNK = 2
#: A gain that makes the closed loop unstable (wrong sign on r; from the paper's x0 it leaves
#: the box |x - xf| <= 1e3 at t = 2.06, see test_compare.py): a diverged row at every point.
DESTABILISING = (1.0, 2.0, 3.0, 4.0)
DESIGNS: dict[str, Any] = {"lqr": controllers.lqr, "unstable": controllers.linear(DESTABILISING)}

#: Every column but the wall-clock times is reproducible bit for bit.
REPRODUCIBLE = [name for name, _ in MAP_COLUMNS if name not in ("solve_time_s", "run_time_s")]
NEEDS_PYARROW = pytest.mark.skipif(
    importlib.util.find_spec("pyarrow") is None, reason='needs pip install ".[parquet]"'
)


def _map(output: Path | None = None, **options: Any) -> RatingMap:
    options.setdefault("chunk_size", CHUNK)
    options.setdefault("workers", 2)
    options.setdefault("progress", False)
    return rate_controllers(Problem(), DESIGNS, VARY, output, **options)


def _equal_tables(a: RatingMap, b: RatingMap) -> None:
    same_columns(a, b, REPRODUCIBLE)


@pytest.fixture(scope="module")
def reference() -> RatingMap:
    return _map()


# -- the table ----------------------------------------------------------------------------


def test_one_row_per_point_and_controller(reference: RatingMap, tmp_path: Path) -> None:
    assert list(reference.columns) == [name for name, _ in MAP_COLUMNS]
    assert reference.controllers == ("lqr", "unstable")
    assert reference.shape == (3, 3)
    assert len(reference) == 9 * 2
    assert np.array_equal(reference["index"], np.arange(18))
    assert np.array_equal(reference["point"], np.repeat(np.arange(9), 2))
    assert list(reference["controller"]) == ["lqr", "unstable"] * 9
    grid = list(itertools.product(*VARY.values()))  # C order, the last parameter fastest
    points = np.column_stack((reference["x0_1"], reference["x0_3"]))
    assert np.array_equal(points, np.repeat(grid, 2, axis=0))
    assert reference.failed == 0
    # The optimum's columns are those of a sweep of the same grid, at every controller's row.
    sweep = ballbeam_cpp.run_sweep(
        Problem(), VARY, tmp_path / "sweep.csv", chunk_size=CHUNK, workers=1, progress=False
    )
    for controller in reference.controllers:
        rows = reference.of(controller)
        assert np.array_equal(rows["J_opt"], sweep["cost"])
        assert np.array_equal(rows["start"], sweep["start"])


def test_lqr_is_rated_as_compare_rates_it(reference: RatingMap) -> None:
    rows = reference.of("lqr")
    for k in (0, 4, 8):
        problem = Problem(x0=(rows["x0_1"][k], 0.0, rows["x0_3"][k], 0.0))
        run = ballbeam_cpp.compare(problem, {"lqr": controllers.lqr(problem)})["lqr"]
        assert rows["J"][k] == run.cost
        assert rows["ratio"][k] == run.ratio
        assert rows["final_error"][k] == run.terminal_error
        assert (rows["max_u"][k], rows["max_theta"][k], rows["max_r"][k]) == (
            run.peak_u,
            run.peak_theta,
            run.peak_r,
        )
        assert not rows["diverged"][k] and not rows["limits_broken"][k]


def test_no_controller_beats_the_optimum(reference: RatingMap) -> None:
    # J* bounds the cost of every control that ends at xf; a controller's run need not (LQR
    # ends ~1e-2 from it) and may cost less than J* by what ending at x(T) instead saves: to
    # first order lambda(T) . (x(T) - xf), lambda(T) being the optimum's final costate (the
    # gradient of J* with respect to the end point), at most |lambda(T)|_1 * final_error
    # (final_error is the max norm). Twice that covers the second-order terms at LQR's
    # terminal errors; 1e-9 covers J*'s accuracy (tol 1e-10) and J's quadrature (rtol 1e-10).
    # Measured: LQR's J is below J* by up to 5e-4 relative, within a bound of 3e-3.
    completed = np.isfinite(reference["ratio"])
    assert np.count_nonzero(completed) == 9  # lqr everywhere; the unstable gain nowhere
    for i in np.flatnonzero(completed):
        problem = Problem(x0=(reference["x0_1"][i], 0.0, reference["x0_3"][i], 0.0))
        costate_T = ballbeam_cpp.solve(problem).costate[:, -1]
        saving = np.abs(costate_T).sum() * reference["final_error"][i] / reference["J_opt"][i]
        assert reference["ratio"][i] >= 1.0 - 2.0 * saving - 1e-9


def test_diverged_rows(reference: RatingMap) -> None:
    rows = reference.of("unstable")
    assert rows["diverged"].all()
    assert set(rows["run_status"]) == {"diverged"}
    assert np.isinf(rows["ratio"]).all()
    assert ((rows["diverged_at"] > 0.0) & (rows["diverged_at"] < 6.0)).all()
    assert reference.diverged_share("unstable") == 1.0
    assert reference.diverged_share("lqr") == 0.0
    assert np.isnan(reference.of("lqr")["diverged_at"]).all()


def test_results_do_not_depend_on_the_workers(reference: RatingMap) -> None:
    _equal_tables(_map(workers=1), reference)


def test_formats_hold_the_same_table(tmp_path: Path, reference: RatingMap) -> None:
    suffixes = [".csv", ".npz"] + ([".parquet"] if importlib.util.find_spec("pyarrow") else [])
    for suffix in suffixes:
        written = _map(tmp_path / f"map{suffix}")
        _equal_tables(written, reference)
        back = read_rating_map(tmp_path / f"map{suffix}")
        _equal_tables(back, reference)
        assert back.controllers == reference.controllers
        assert back.shape == ((3, 3) if suffix != ".csv" else ())  # a CSV table keeps no axes


def test_a_sweep_table_is_not_a_map(tmp_path: Path) -> None:
    path = tmp_path / "sweep.csv"
    ballbeam_cpp.run_sweep(Problem(), {"x0_1": (1.0, 2.0)}, path, progress=False)
    with pytest.raises(ValueError, match="is not a ballbeam-cpp rating map table"):
        read_rating_map(path)


def test_zero_optimal_cost_at_the_target() -> None:
    # At x0 = xf nothing is to be done: J* = 0 and a controller that does nothing is optimal.
    table = rate_controllers(None, [controllers.lqr], {"x0_1": (0.0, 1.0)}, progress=False)
    assert table["ratio"][0] == 1.0
    assert table["J"][0] == 0.0
    assert table["ratio"][1] > 0.99


def test_the_optimum_replayed_from_a_factory_returning_none() -> None:
    table = rate_controllers(
        None, {"replayed": lambda problem: None}, {"x0_1": (1.0, 2.0)}, progress=False
    )
    # The replay reproduces J* to ~3e-10 (test_compare.py's OPEN_LOOP_RTOL is 1e-6).
    assert np.allclose(table["ratio"], 1.0, rtol=0.0, atol=1e-6)


def test_a_failed_optimum_is_a_row() -> None:
    # r_max = 1.5 is below the ball's start at r = 2: infeasible (Ipopt says so quickly); the
    # limits make collocation the method.
    designs = {"lqr": controllers.lqr, "replayed": lambda problem: None}
    table = rate_controllers(None, designs, {"r_max": (1.5, 3.0)}, tol=1e-8, progress=False)
    assert list(table["method"]) == ["collocation"] * 4
    assert list(table["status"]) == ["infeasible"] * 2 + ["converged"] * 2
    assert table.failed == 1
    lqr, replayed = table.of("lqr"), table.of("replayed")
    assert np.isnan(lqr["J_opt"][0]) and np.isnan(lqr["ratio"][0])
    assert np.isfinite(lqr["J"][0])  # the controller still ran
    assert lqr["limits_broken"][0] and lqr["violations"][0] == "r_max"  # it starts at r = 2
    assert replayed["run_status"][0] == "not_run"
    assert replayed["run_message"][0].startswith("no optimum to replay: ")
    assert replayed["run_status"][1] == "completed"


def test_every_built_in_controller_makes_a_map(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from ballbeam_cpp.cli import _BUILT_IN

    output = tmp_path / "every.csv"
    chosen = [flag for name in _BUILT_IN for flag in ("--controller", name)]
    grid = ["--vary", "x0_1=1,2", "--gain", "-1,-2,11,5", "--no-progress"]
    assert main(["compare", *chosen, *grid, "--output", str(output)]) == 0, capsys.readouterr()
    table = read_rating_map(output)
    assert table.controllers == tuple(_BUILT_IN)
    assert set(table["run_status"]) == {"completed"}
    for name in ("lqr", "hauser", "cascade-pd"):  # made from the point's problem alone
        rows = table.of(name)
        for k, r0 in enumerate((1.0, 2.0)):
            problem = Problem(x0=(r0, 0.0, 0.0, 0.0))
            made = _BUILT_IN[name](None, problem)  # type: ignore[arg-type]
            assert rows["J"][k] == ballbeam_cpp.compare(problem, {name: made})[name].cost


def test_a_free_final_time_is_refused() -> None:
    free = Problem(free_T=True, time_weight=1.0)
    with pytest.raises(ValueError, match="controllers are rated on a fixed final time"):
        rate_controllers(free, [controllers.lqr], {"x0_1": (1.0,)}, progress=False)


def test_controllers_are_checked_before_any_solve() -> None:
    with pytest.raises(TypeError, match="controller 'law': a callable in a rating map is a "):
        rate_controllers(None, {"law": lambda t, x: 0.0}, {"x0_1": (1.0,)}, progress=False)
    with pytest.raises(TypeError, match="controller 'bad' must be a Controller"):
        rate_controllers(None, {"bad": 3}, {"x0_1": (1.0,)}, progress=False)
    with pytest.raises(TypeError, match="its factory must return a Controller"):
        rate_controllers(None, {"bad": lambda problem: 3}, {"x0_1": (1.0,)}, progress=False)
    with pytest.raises(ValueError, match="LQR needs xf to be an equilibrium"):
        rate_controllers(None, [controllers.lqr], {"xf_2": (1.0,)}, progress=False)
    with pytest.raises(ValueError, match="resume needs the output table"):
        rate_controllers(None, [controllers.lqr], {"x0_1": (1.0,)}, resume=True)


# -- interruption and resume --------------------------------------------------------------


@pytest.mark.parametrize("suffix", [".csv", pytest.param(".parquet", marks=NEEDS_PYARROW)])
def test_interrupt_then_resume_gives_the_uninterrupted_table(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, suffix: str, reference: RatingMap
) -> None:
    path = tmp_path / f"map{suffix}"
    interrupt_after(monkeypatch, 2)
    with pytest.raises(KeyboardInterrupt):
        _map(path)
    partial = read_rating_map(path)
    assert len(partial) == 2 * CHUNK * 2  # two chunks of two points, two controllers each
    monkeypatch.undo()
    with pytest.raises(ValueError, match="exists: resume it"):
        _map(path)
    resumed = _map(path, resume=True)
    _equal_tables(resumed, reference)
    _equal_tables(read_rating_map(path), reference)
    # The rows done before the interruption were kept, not solved again.
    kept = np.isin(resumed["index"], partial["index"])
    assert np.array_equal(np.sort(resumed["run_time_s"][kept]), np.sort(partial["run_time_s"]))


def test_resume_refuses_another_maps_table(tmp_path: Path) -> None:
    path = tmp_path / "map.csv"
    _map(path)
    with pytest.raises(ValueError, match=r"another rating map: row 1 has controller='unstable'"):
        rate_controllers(
            Problem(),
            {"lqr": DESIGNS["lqr"], "other": DESIGNS["unstable"]},
            VARY,
            path,
            chunk_size=CHUNK,
            resume=True,
            progress=False,
        )
    with pytest.raises(ValueError, match=r"another rating map: row 0 has T=6\.0"):
        rate_controllers(Problem(T=5.0), DESIGNS, VARY, path, resume=True, progress=False)


# -- the CLI ------------------------------------------------------------------------------

_CLI = [
    "compare",
    "--vary",
    "x0_1=1:3:3",
    "--vary",
    "x0_3=-0.2:0.2:3",
    "--controller",
    "lqr",
    "--controller",
    "linear",
    "--gain",
    ",".join(map(str, DESTABILISING)),
    "--chunk-size",
    str(CHUNK),
]


def test_cli_rating_map_with_plot(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], reference: RatingMap
) -> None:
    output, plot = tmp_path / "map.npz", tmp_path / "map.png"
    code = main([*_CLI, "--output", str(output), "--plot", str(plot)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "RatingMap: 9 points, 2 controllers, 0 failed" in captured.out
    assert "9/9" in captured.err  # the progress bar
    assert plot.read_bytes().startswith(b"\x89PNG")
    table = read_rating_map(output)
    assert table.controllers == ("lqr", "linear")
    assert np.array_equal(table["J"], reference["J"])  # the same runs as from Python
    assert table.diverged_share("linear") == 1.0


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["--vary", "x0_9=1:2:3"], "--vary 'x0_9=1:2:3': unknown parameter 'x0_9'"),
        (["--vary", "x0_1=1:2"], "--vary 'x0_1=1:2': a range is START:STOP:COUNT"),
        (["--vary", "x0_1=1,2", "--json"], "--json prints one comparison"),
        (["--vary", "x0_1=1,2", "--vary", "x0_1=3,4"], "--vary x0_1 given twice"),
        (["--workers", "2"], "--workers applies to a rating map (--vary) only"),
        (["--resume"], "--resume applies to a rating map (--vary) only"),
        (["--cold"], "--cold applies to a rating map (--vary) only"),
        (["--max-time", "1"], "--max-time applies to a rating map (--vary) only"),
        (["--vary", "x0_1=1,2", "--controller", "linear"], "linear needs --gain"),
        (
            ["--vary", "T=4,6", "--vary", "R=1,2", "--vary", "x0_1=1,2", "--plot", "p.png"],
            "--plot draws J/J* over one or two varied parameters",
        ),
    ],
)
def test_cli_usage_errors_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], arguments: list[str], message: str
) -> None:
    os.chdir(tmp_path)
    output = tmp_path / "map.csv"
    code = main(["compare", "--controller", "lqr", *arguments, "--output", str(output)])
    captured = capsys.readouterr()
    assert code == 2, captured.err
    assert message in captured.err
    assert "Traceback" not in captured.err
    assert not output.exists()


def test_cli_max_time_bounds_each_points_optimum(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # At x0 = (-6, 0, 1, 0), outside docs/guide/range.md, shooting's continuation takes about
    # 7 s to give up and the hybrid fallback minutes: --max-time makes each point a row with
    # status time_limit instead (the fallback is not tried on a point out of time).
    output = tmp_path / "map.csv"
    grid = ["--vary", "x0_1=-6", "--vary", "x0_3=1.0", "--max-time", "0.2", "--no-progress"]
    assert main(["compare", "--controller", "lqr", *grid, "--output", str(output)]) == 1
    table = read_rating_map(output)
    assert table["status"].tolist() == ["time_limit"]
    assert "1 failed" in capsys.readouterr().out


def test_cli_map_needs_an_output(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["compare", "--controller", "lqr", "--vary", "x0_1=1,2"]) == 2
    assert "compare --vary needs --output FILE" in capsys.readouterr().err


def test_cli_user_controller_that_raises_exits_1(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    module = tmp_path / "mine.py"
    module.write_text("def law(t, x):\n    raise RuntimeError('boom')\n", encoding="utf-8")
    output = tmp_path / "map.csv"
    arguments = ["--vary", "x0_1=1,2", "--output", str(output), "--no-progress"]
    code = main(["compare", "--controller", f"{module}:law", *arguments])
    captured = capsys.readouterr()
    assert code == 1
    assert "a controller raised an exception" in captured.err
    assert "RuntimeError: boom" in captured.err


def test_cli_interrupted_map_exits_130_and_resumes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    output = tmp_path / "map.csv"
    interrupt_after(monkeypatch, 1)
    assert main([*_CLI, "--output", str(output), "--no-progress"]) == 130
    assert "interrupted; the points done are saved in" in capsys.readouterr().err
    monkeypatch.undo()
    assert main([*_CLI, "--output", str(output), "--no-progress", "--resume"]) == 0
    whole = tmp_path / "whole.csv"
    assert main([*_CLI, "--output", str(whole), "--no-progress"]) == 0
    _equal_tables(read_rating_map(output), read_rating_map(whole))


# -- the figure ---------------------------------------------------------------------------


def _drawn(monkeypatch: pytest.MonkeyPatch, table: RatingMap, path: Path) -> Any:
    """Draw ``table`` to ``path`` and return the figure drawn."""
    saved = []
    original = plot_module._save

    def keep(figure: Any, target: Any) -> None:
        saved.append(figure)
        original(figure, target)

    monkeypatch.setattr(plot_module, "_save", keep)
    plot_module.plot_rating_map(table, path)
    return saved[0]


def test_heat_maps_mark_the_diverged_points(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, reference: RatingMap
) -> None:
    pytest.importorskip("matplotlib")
    figure = _drawn(monkeypatch, reference, tmp_path / "map.png")
    assert (tmp_path / "map.png").read_bytes().startswith(b"\x89PNG")
    panels = [axes for axes in figure.axes if axes.get_title()]
    assert [axes.get_title() for axes in panels] == [
        "lqr: diverged at 0 %",
        "unstable: diverged at 100 %",
    ]
    for axes, name in zip(panels, reference.controllers):
        crosses = [line for line in axes.get_lines() if line.get_marker() == "x"]
        marked = {(x, y) for line in crosses for x, y in zip(line.get_xdata(), line.get_ydata())}
        rows = reference.of(name)
        expected = {(t, r) for t, r, d in zip(rows["x0_3"], rows["x0_1"], rows["diverged"]) if d}
        assert marked == expected
    norms = {id(mesh.norm) for axes in panels for mesh in axes.collections[:1]}
    assert len(norms) == 1  # one colour scale for all
    (norm,) = {mesh.norm for axes in panels for mesh in axes.collections[:1]}
    assert type(norm).__name__ == "LogNorm"
    assert norm.vmin == np.min(reference["ratio"][np.isfinite(reference["ratio"])])


def test_one_varied_parameter_draws_lines(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    table = rate_controllers(None, DESIGNS, {"x0_1": (1.0, 2.0, 3.0)}, progress=False)
    plot_module.plot_rating_map(table, tmp_path / "line.png")
    assert (tmp_path / "line.png").read_bytes().startswith(b"\x89PNG")
    with pytest.raises(ValueError, match="plot_rating_map draws J/J\\* over one or two"):
        plot_module.plot_rating_map(
            rate_controllers(None, DESIGNS, {"x0_1": (1.0,)}, progress=False), tmp_path / "p.png"
        )


# -- misc ---------------------------------------------------------------------------------


def test_summary_and_exports(reference: RatingMap) -> None:
    assert ballbeam_cpp.rate_controllers is rate_controllers
    assert ballbeam_cpp.read_rating_map is read_rating_map
    text = str(reference)
    assert text.startswith("RatingMap: 9 points, 2 controllers, 0 failed")
    assert "unstable    100.0 %" in text
    assert repr(reference) == (
        "RatingMap(points=9, varied={'x0_1': 3, 'x0_3': 3}, controllers=('lqr', 'unstable'))"
    )
    frame = reference.to_pandas()
    assert frame.index.name == "index"
    assert list(frame.columns) == [name for name, _ in MAP_COLUMNS if name != "index"]
    assert np.array_equal(frame["ratio"].to_numpy(), reference["ratio"])
    assert reference.grid("J", "lqr")[1, 1] == reference.of("lqr")["J"][4]
