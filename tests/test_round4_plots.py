"""Issue 27, item 6: figures a reader can read. Every figure of every shipped game (and of a
3-state discounted game and a discounted game of sub-populations) is drawn with the Agg renderer
and checked on its artists by :func:`mftg_cli.plots.common.layout_problems`: every text inside
the figure, no two texts overlapping, value labels inside their axes and off the lines, legends
off the data. Then the cases named in the issue, on the data and artists behind the figures."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from matplotlib.text import Text

from mftg_cli import api
from mftg_cli.coordinator.solution import Solution
from mftg_cli.coordinator.solver import solve
from mftg_cli.game.compile import load_game
from mftg_cli.game.compiled import CompiledGame
from mftg_cli.plots import convergence as pc
from mftg_cli.plots import trajectory as ptr
from mftg_cli.plots.common import layout_problems, new_figure, place_labels
from mftg_cli.plots.figures import WHATS, figure_for

ROOT = Path(__file__).resolve().parents[1]
GAMES = ROOT / "games"
R = 6  # small grids: the layout, not the numbers, is under test

_SOLVED: dict[str, tuple[CompiledGame, Solution]] = {}


def _discounted_copy(name: str, tmp: Path) -> Path:
    """A shipped finite-horizon game made discounted (gamma = 0.8), its reward one expression."""
    text = (GAMES / f"{name}.yaml").read_text()
    text = text.replace(f"name: {name}", f"name: {name}_discounted")
    text = text.replace("horizon: 2\n", "horizon: infinite\ndiscount: 0.8\n")
    text = text.replace('reward:\n  default: 0\n  2: "m2"', 'reward: "m2"')
    out = tmp / f"{name}_discounted.yaml"
    out.write_text(text)
    return out


def _game(name: str, tmp: Path) -> tuple[CompiledGame, Solution]:
    if name not in _SOLVED:
        path = GAMES / f"{name}.yaml"
        if not path.exists():  # pairwise_discounted, two_kinds_discounted: made here
            path = _discounted_copy(name.removesuffix("_discounted"), tmp)
        game = load_game(path)
        _SOLVED[name] = (game, solve(game, R, R))
    return _SOLVED[name]


def _draw(game: CompiledGame, sol: Solution, what: str, **kw: Any) -> tuple[Any, Any]:
    data, render = figure_for(game, sol, what, cli=False, **kw)
    return data, render()


CASES: list[tuple[str, str, dict[str, Any]]] = [
    *[(g, "values", {}) for g in ("example1", "example2", "two_node", "discontinuous",
                                  "example1_discounted", "pairwise", "two_kinds",
                                  "pairwise_discounted", "two_kinds_discounted")],
    *[(g, "trajectory", {}) for g in ("example1", "example2", "two_node", "discontinuous",
                                      "example1_discounted", "pairwise", "two_kinds",
                                      "pairwise_discounted", "two_kinds_discounted")],
    *[(g, "reachable", {}) for g in ("example1", "example2", "two_node", "example1_discounted",
                                     "pairwise", "two_kinds", "pairwise_discounted")],
    ("example1", "values", {"surface": True}),
    ("example1", "values", {"slice_": "x1=0.7071"}),
    ("example1", "values", {"nu": np.array([0.3, 0.7])}),
    ("example1", "values", {"mu": np.array([0.3, 0.7])}),
    ("example1", "values", {"over": "x1"}),
    ("example1", "reachable", {"t": [1]}),
    ("example1_discounted", "trajectory", {"steps": 30}),
    ("example1_discounted", "convergence", {}),
    ("pairwise", "values", {"mu": np.array([0.2, 0.3, 0.5])}),
    ("pairwise_discounted", "convergence", {}),
    ("two_kinds", "values", {"over": "f1"}),
    ("two_kinds", "values", {"over": "f1,y1"}),
    ("two_kinds_discounted", "values", {"over": "f1"}),
]  # fmt: skip


IDS = [f"{n}-{w}-{'-'.join(k) or 'default'}" for n, w, k in CASES]
#: the cases the quick suite runs (one per kind of figure, a sub-population and a discounted
#: game among them); the other cases are long-running checks (``make test-slow``, CI)
QUICK = {"example1-values-default", "two_kinds-trajectory-default",
         "example1_discounted-trajectory-default", "example1_discounted-convergence-default",
         "pairwise-values-mu", "pairwise-reachable-default"}  # fmt: skip
PARAMS = [pytest.param(*case, id=i, marks=() if i in QUICK else pytest.mark.slow)
          for case, i in zip(CASES, IDS, strict=True)]  # fmt: skip


@pytest.mark.parametrize(("name", "what", "kw"), PARAMS)
def test_every_figure_reads_cleanly(name: str, what: str, kw: dict[str, Any],
                                    tmp_path_factory: pytest.TempPathFactory) -> None:  # fmt: skip
    """Before issue 27 these failed: the discounted trajectory's labels on each other and on the
    lines, ``values --mu`` on pairwise clipped its title at both edges, the labels of ``values
    --nu``/``--over`` stood outside the axes, a reachable set's end label outside its axes."""
    game, sol = _game(name, tmp_path_factory.mktemp("games"))
    _, fig = _draw(game, sol, what, **kw)
    assert layout_problems(fig) == []


# ----------------------------------------------------------------------------- the checker
def test_layout_checker_sees_each_kind_of_problem() -> None:
    """The checker the test above relies on: each problem drawn on purpose is reported."""
    fig = new_figure(figsize=(4, 3))
    ax = fig.subplots()
    ax.plot([0, 1], [0, 1], "o-", label="data")
    ax.legend(loc="center")  # over the line through (0.5, 0.5)
    ax.annotate("on the line", (0.5, 0.5), ha="center", va="center")
    ax.annotate("outside", (1.0, 0.5), xytext=(30, 0), textcoords="offset points")
    ax.text(0.1, 0.9, "one text")
    ax.text(0.1, 0.9, "two texts")
    fig.suptitle("a title far too long for a figure four inches wide, clipped at both edges")
    problems = "\n".join(layout_problems(fig))
    assert "sticks out of the figure" in problems
    assert "'one text' and 'two texts' overlap" in problems
    assert "'on the line' lies on the line 'data'" in problems
    assert "'outside' is outside its axes" in problems
    assert "the legend covers 'data'" in problems
    clean = new_figure(figsize=(4, 3), layout="constrained")
    a2 = clean.subplots()
    a2.plot([0, 1], [0, 1], "o-", label="data")
    a2.legend(loc="upper left")
    assert layout_problems(clean) == []


def test_labels_are_placed_clear_of_lines_and_each_other() -> None:
    """Two crossing curves with a label at every point: each label placed is inside the axes,
    off both lines and off the other labels (the checker agrees), and the settled tail of the
    curves gets labels too where there is room."""
    fig = new_figure(figsize=(5, 3.5), layout="constrained")
    ax = fig.subplots()
    t = np.arange(6.0)
    a, b = 0.5 + 0.1 * t, 1.0 - 0.1 * t
    ax.plot(t, a, "o-")
    ax.plot(t, b, "s--", mfc="none")
    items = [(float(x), float(v), f"{v:.4f}", "black", below)
             for x, v, w in zip(t, a, b, strict=True) for v, below in ((v, v < w),)]  # fmt: skip
    items += [(float(x), float(w), f"{w:.4f}", "black", w < v)
              for x, v, w in zip(t, a, b, strict=True)]  # fmt: skip
    placed = place_labels([(ax, items)])
    assert len(placed) >= 8  # most of the 12 find a spot
    assert layout_problems(fig) == []


# ----------------------------------------------------------------------------- named cases
@pytest.mark.slow
def test_coinciding_trajectories_both_visible(tmp_path: Path) -> None:
    """example1_discounted's max-min and min-max trajectories coincide: the max-min curve
    (small filled circles, solid) is drawn above the min-max one (larger hollow squares,
    dashed), so both show, and the figure says they coincide."""
    game, sol = _game("example1_discounted", tmp_path)
    data, fig = _draw(game, sol, "trajectory")
    assert ptr.SAME_NOTE in data.notes
    value_ax = fig.axes[-1]
    maxmin, minmax = value_ax.get_lines()[:2]
    np.testing.assert_array_equal(maxmin.get_ydata(), data.panel("value").arrays["maxmin"])
    assert maxmin.get_zorder() > minmax.get_zorder()
    assert (maxmin.get_marker(), maxmin.get_linestyle()) == ("o", "-")
    assert (minmax.get_marker(), minmax.get_linestyle()) == ("s", "--")
    assert minmax.get_markerfacecolor() == "none"
    assert minmax.get_markersize() > maxmin.get_markersize() + 2  # a ring around the circle
    legend = value_ax.get_legend()
    texts = [t.get_text() for t in legend.get_texts()]
    assert any(s.startswith("max-min") for s in texts)
    assert any(s.startswith("min-max") for s in texts)
    assert "coincide" in legend.get_title().get_text()


@pytest.mark.slow
def test_settled_trajectory_is_not_labelled_again_and_again(tmp_path: Path) -> None:
    """A label repeating the one before it on its curve is left out ("5.3651" ten times)."""
    game, sol = _game("example1_discounted", tmp_path)
    _, fig = _draw(game, sol, "trajectory")
    texts = [t.get_text() for t in fig.axes[-1].texts]
    assert texts and len(texts) == len(set(texts))


@pytest.mark.slow
def test_stationary_figures_have_no_t(tmp_path: Path) -> None:
    """A stationary solution has one value function: no "t = 0" and no ``J_{cor,0}`` on its
    value figures; the trajectory's value axis says it is the stationary value."""
    game, sol = _game("example1_discounted", tmp_path)
    for what, kw in (("values", {}), ("trajectory", {}), ("reachable", {}),
                     ("values", {"slice_": "x1=0.7071"}), ("values", {"surface": True}),
                     ("values", {"nu": np.array([0.3, 0.7])})):  # fmt: skip
        _, fig = _draw(game, sol, what, **kw)
        joined = "\n".join(t.get_text() for t in fig.findobj(Text))
        joined += "\n".join(ax.get_xlabel() + ax.get_ylabel() for ax in fig.axes)
        assert "t = 0" not in joined and r"\mathrm{cor},0" not in joined, (what, kw)
        if what == "values":  # a trajectory's mean fields are indexed by its steps: mu_t
            assert r"\mathrm{cor},t" not in joined and "_t(" not in joined, kw
        # an empty subscript written as _( set the parenthesis as a subscript: mu_(x^1)
        assert "_(" not in joined, (what, kw)
    _, fig = _draw(game, sol, "trajectory")
    assert fig.axes[-1].get_ylabel().startswith("stationary value")


def test_convergence_draws_only_measured_sweeps(tmp_path: Path) -> None:
    """The bound is measured at the full sweeps only: markers there, no line through the
    evaluation sweeps between them (sweep 4 to 235 was joined), which are a shaded band."""
    game, sol = _game("example1_discounted", tmp_path)
    data, fig = _draw(game, sol, "convergence")
    a = data.panels[0].arrays
    assert sol.convergence is not None
    h = np.asarray(sol.convergence.history)
    np.testing.assert_array_equal(a["sweeps"], h[:, 0])
    gaps = np.flatnonzero(np.diff(h[:, 0]) > 1)
    runs = np.column_stack([h[gaps, 0] + 1, h[gaps + 1, 0] - 1])
    np.testing.assert_array_equal(a["evaluation_runs"], runs)
    assert len(gaps) >= 1  # this solve has evaluation sweeps
    ax = fig.axes[0]
    curves = [ln for ln in ax.get_lines() if len(ln.get_xdata()) == len(h)]
    assert len(curves) == 2
    assert all(ln.get_linestyle() == "None" for ln in curves)
    assert len(ax.patches) == len(gaps)  # one band a run of evaluation sweeps


def test_convergence_title_says_how_the_bound_compares(tmp_path: Path) -> None:
    """The title says "bound ... <= tolerance" only when it is: a record whose bound is above
    the tolerance is titled with ">" (the record itself is checked on reading, issue 27 item 1)."""
    import dataclasses

    game, sol = _game("example1_discounted", tmp_path)
    conv = sol.convergence
    assert conv is not None
    bad = dataclasses.replace(sol, convergence=dataclasses.replace(
        conv, error_bound=0.5, tolerance=1e-9))  # fmt: skip
    data = pc.convergence_data(game, bad)
    assert "$>$ tolerance" in data.panels[0].title and "<=" not in data.notes[0]
    good = pc.convergence_data(game, sol)
    assert r"$\leq$ tolerance" in good.panels[0].title


def test_box_with_one_candidate_is_drawn(tmp_path: Path) -> None:
    """example2's Red reachable set at mu0 is one point (listed twice): its box of J_{t+1} was
    an empty frame (matplotlib's 'nearest' cells of zero height); now one row of cells."""
    game, sol = _game("example2", tmp_path)
    data, fig = _draw(game, sol, "reachable")
    y = data.panel("box").arrays["y"]
    assert np.ptp(y) < 1e-12
    mesh = [c for ax in fig.axes for c in ax.collections if type(c).__name__ == "QuadMesh"]
    assert mesh and mesh[0].get_array().size == len(data.panel("box").arrays["x"])


def test_every_figure_kind_is_documented() -> None:
    """``mftg.plot``'s docstring and ``mftg plot --help`` list every kind (convergence was
    missing from the docstring's list and the command's summary)."""
    from tests.conftest import invoke

    code, help_text, _ = invoke("plot", "--help")
    assert code == 0
    doc = api.plot.__doc__
    assert doc is not None
    kinds = doc.split("The kinds:")[1].split(".\n")[0]
    for what in WHATS:
        assert f"``{what}``" in kinds, what
        assert what in help_text, what


def test_sweep_figure_of_a_stationary_game_has_no_t(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``mftg sweep --plot`` of a discounted game labelled its values ``J_{cor,0}`` at
    ``(mu_0, nu_0)``: a stationary value has no t. A finite-horizon sweep keeps its t = 0."""
    from mftg_cli.plots import sweep as psw

    captured: list[Any] = []
    def keep(fig: Any, path: Path) -> Path:
        captured.append(fig)
        return path

    monkeypatch.setattr(psw, "save", keep)

    def rows(game: str) -> list[dict[str, Any]]:
        return [{"values": {"rho": rho}, "resolution": {"blue": 6, "red": 6},
                 "lower_value": 0.5 + rho, "upper_value": 0.6 + rho, "status": "ok",
                 "game": str(GAMES / game)} for rho in (0.4, 0.6)]  # fmt: skip

    for game, stationary in (("example1_discounted.yaml", True), ("example1.yaml", False)):
        psw.write_plot(rows(game), ["rho"], tmp_path / "s.png")
        fig = captured.pop()
        texts = "\n".join(t.get_text() for t in fig.findobj(Text))
        assert (r"\mathrm{cor},0" not in texts) is stationary, game
        assert ("stationary value" in fig.axes[0].get_ylabel()) is stationary
        assert layout_problems(fig) == []


def test_labels_side_by_side_keep_a_gap_that_does_not_read_as_one_number() -> None:
    """Labels of neighbouring points at one height (a settled trajectory's '0.48260.4763...'):
    two labels placed on the same row are at least 10 px apart (about two characters at 7 pt
    and 100 dpi), else the second takes another spot or is left out. The points are spaced so
    that a label's width plus a few pixels fits between them, which the 4 px gap allowed."""
    from mftg_cli.plots.common import renderer_of, text_box

    fig = new_figure(figsize=(4, 3), dpi=100)
    ax = fig.add_axes((0.1, 0.1, 0.8, 0.8))  # fixed axes: the pixel spacing below stays true
    ax.set_xlim(0, 10)
    ax.set_ylim(0, 1)
    fig.canvas.draw()
    r = renderer_of(fig)
    probe = ax.annotate("0.4828", (0, 0), fontsize=7)
    width = text_box(probe, r).width
    probe.remove()
    px_per_unit = ax.get_window_extent(r).width / 10
    step = (width + 7) / px_per_unit  # 7 px between neighbours' labels on one row
    xs = [1 + k * step for k in range(5)]
    placed = place_labels([(ax, [(x, 0.5, "0.4828", "black", False) for x in xs])])
    boxes = [text_box(a, r) for a in placed]
    assert len(boxes) >= 2
    for i, a in enumerate(boxes):
        for b in boxes[i + 1:]:
            if min(a.y1, b.y1) - max(a.y0, b.y0) > 0:  # on the same row
                assert max(a.x0, b.x0) - min(a.x1, b.x1) >= 10.0
