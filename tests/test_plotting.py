"""Figures from real RunResults (plotting) and the live mission display (display)."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from matplotlib.figure import Figure

from rps_pivot.mission.display import MissionDisplay, robot_colours, spill_rgba
from rps_pivot.model.geometry import Packing, spill_from_packing
from rps_pivot.model.world import SpillWorld
from rps_pivot.studies import plotting
from rps_pivot.studies.scenarios import run_local, scenario_config

ITERATIONS = 300


@pytest.fixture(scope="module")
def runs():
    """Real short runs: N = 3 circle with snapshots, N = 2 square (one planet)."""
    three = run_local(
        scenario_config("sc2", n_robots=3, seed=0, max_iterations=ITERATIONS), snapshot_every=100
    )
    two = run_local(
        scenario_config(
            "sc1", n_robots=2, shape="square", seed=1, max_iterations=ITERATIONS, safety="apf"
        )
    )
    return {3: three, 2: two}


def with_k_stop(result, k_stop):
    return dataclasses.replace(result, summary={**result.summary, "k_stop": k_stop})


def n_lines_of_trajectories(n_robots: int) -> int:
    # outline + per planet (path, start, end) + pivot marker
    return 1 + 3 * (n_robots - 1) + 1


def test_packing_of_rebuilds_the_config_packing(runs):
    square = plotting.packing_of(runs[2])
    assert square.shape == "square"
    assert square.center == (0.0, 0.0)
    assert square.polygon().area == pytest.approx(
        2.0 * 1.0**2, rel=1e-9
    )  # square of circumradius 1
    assert plotting.arena_bounds(runs[3]) == (-1.5, 1.5, -1.5, 1.5)


def test_packing_of_missing_key_raises():
    bad = SimpleNamespace(config={"shape": "circle"})
    with pytest.raises(ValueError, match="packing_radius"):
        plotting.packing_of(bad)


def test_fig4_has_four_panels_and_trajectory_lines(runs):
    fig = plotting.fig4_trajectories({"circle": runs[3], "square": runs[2]})
    assert isinstance(fig, Figure)
    assert len(fig.axes) == 4
    # paper order: triangle, square, hexagon, circle -> present ones first
    assert [ax.get_title() for ax in fig.axes[:2]] == ["square packing", "circle packing"]
    assert len(fig.axes[0].lines) == n_lines_of_trajectories(2)
    assert len(fig.axes[1].lines) == n_lines_of_trajectories(3)
    assert not fig.axes[2].axison and not fig.axes[3].axison
    path = fig.axes[1].lines[1]  # first planet's path
    np.testing.assert_allclose(path.get_xdata(), runs[3].series["poses"][:, 0, 1])
    assert fig.axes[1].texts[0].get_text() == "1"


def test_fig4_rejects_more_than_four(runs):
    with pytest.raises(ValueError, match="1 to 4"):
        plotting.fig4_trajectories({f"s{i}": runs[3] for i in range(5)})


def test_fig5_picks_nearest_snapshot_and_draws_it(runs):
    res = runs[3]
    assert sorted(res.snapshots) == [0, 100, 200]
    fig = plotting.fig5_snapshots(res, [0, 140, 290])
    assert [ax.get_title() for ax in fig.axes] == ["k = 0", "k = 100", "k = 200"]
    ax = fig.axes[2]
    image = ax.images[0].get_array()
    np.testing.assert_array_equal(image[..., 3] > 0, res.snapshots[200])
    # trajectories stop at the snapshot
    assert len(ax.lines[1].get_xdata()) == 201


def test_fig5_needs_snapshots(runs):
    with pytest.raises(ValueError, match="snapshot"):
        plotting.fig5_snapshots(runs[2], [0])


def test_fig7_two_rows_per_team_size(runs):
    fig = plotting.fig7_team_sizes({3: runs[3], 2: runs[2]})
    assert len(fig.axes) == 4
    titles = [ax.get_title() for ax in fig.axes]
    assert titles == [
        "N = 2: initial",
        "N = 3: initial",
        "N = 2: trajectories",
        "N = 3: trajectories",
    ]
    top = fig.axes[1]
    assert len(top.patches) == 1  # the darker packing disc
    assert len(top.lines) == 3  # two planets + pivot
    np.testing.assert_allclose(top.lines[0].get_xdata(), [runs[3].series["poses"][0, 0, 1]])


def test_fig9abc_numbers(runs):
    res3 = with_k_stop(runs[3], 50)
    fig = plotting.fig9abc({3: res3, 2: runs[2]})
    ax_a, ax_b, ax_c = fig.axes
    assert ax_b.get_yscale() == "log"
    assert "m²" in ax_a.get_ylabel() and "(m" in ax_c.get_ylabel()
    # (a): N=2 line, then N=3 line and its star at k_stop = 50
    star = ax_a.lines[2]
    assert star.get_marker() == "*"
    assert star.get_xdata()[0] == 50
    assert star.get_ydata()[0] == pytest.approx(res3.series["area"][50])
    # (b): one planet uses the pivot form
    np.testing.assert_allclose(ax_b.lines[0].get_ydata(), runs[2].series["lyapunov_pivot"])
    assert "pivot form" in ax_b.lines[0].get_label()
    np.testing.assert_allclose(ax_b.lines[1].get_ydata(), res3.series["lyapunov_pairwise"])
    # (c): distance of all planets (pivot excluded)
    expected = runs[3].series["distance"][-1, 1:].sum()
    assert ax_c.lines[1].get_ydata()[-1] == pytest.approx(expected, rel=1e-6)
    assert expected > 0.1


def test_plot_area_labels_and_errors(runs):
    fig = plotting.plot_area([runs[3], runs[2]], ["a", "b"])
    ax = fig.axes[0]
    assert [line.get_label() for line in ax.lines] == ["a", "b"]  # no k_stop: no stars
    np.testing.assert_allclose(ax.lines[0].get_ydata(), runs[3].series["area"])
    with pytest.raises(ValueError, match="2 results"):
        plotting.plot_area([runs[3], runs[2]], ["a"])
    with pytest.raises(ValueError, match="at least one"):
        plotting.plot_area([])


def test_save_figure_writes_png_atomically(runs, tmp_path: Path):
    path = plotting.save_figure(plotting.fig9abc({3: runs[3]}), tmp_path / "f.png")
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 1000
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.png"]
    with pytest.raises(ValueError, match="PNG"):
        plotting.save_figure(Figure(), tmp_path / "f.pdf")
    with pytest.raises(ValueError, match="does not exist"):
        plotting.save_figure(Figure(), tmp_path / "missing" / "f.png")


def test_save_run_figures(runs, tmp_path: Path):
    files = plotting.save_run_figures(runs[2], tmp_path)
    assert [f.name for f in files] == ["trajectories.png", "area.png"]
    assert all(f.stat().st_size > 1000 for f in files)


# -- display ---------------------------------------------------------------------------------


def make_world():
    packing = Packing("circle", 0.8)
    world = SpillWorld.from_geometry(
        (-1.6, 1.6, -1.0, 1.0), spill_from_packing(packing), packing, 0.02
    )
    return world, packing


def test_robot_colours_match_the_robotarium_map():
    from robotarium_shim.figure import robot_colormap

    np.testing.assert_allclose(robot_colours(6), robot_colormap(6))
    with pytest.raises(ValueError):
        robot_colours(-1)


def test_spill_rgba_alpha():
    mask = np.array([[True, False], [False, True]])
    img = spill_rgba(mask, (0.1, 0.2, 0.3, 0.5))
    np.testing.assert_allclose(img[..., 3], [[0.5, 0.0], [0.0, 0.5]])
    np.testing.assert_allclose(img[0, 1, :3], [0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match="2-D"):
        spill_rgba(np.zeros(3, bool))


def test_display_updates_artists_in_place():
    world, packing = make_world()
    fig = Figure()
    ax = fig.add_subplot()
    ax.set_xlim(-1.7, 1.7)
    ax.set_ylim(-1.1, 1.1)
    display = MissionDisplay(ax, world, packing)
    assert ax.get_xlim() == (-1.7, 1.7)  # imshow did not change the view
    image, lines, outline = display.image, None, display.outline
    alpha0 = np.array(image.get_array()[..., 3])
    assert (alpha0 > 0).sum() == np.count_nonzero(world.spill & world.in_packing)

    rec = SimpleNamespace(poses=[])
    for k in range(400):
        poses = np.array([[0.0, 0.5 + 0.001 * k, -0.5], [0.0, 0.0, 0.2], [0.0, 0.0, 0.0]])
        rec.poses.append(poses.astype(np.float32))
    world.spill[:, : world.nx // 2] = False  # left half cleaned
    display.update(poses, rec)
    lines = list(display.lines)
    n_artists = len(ax.get_children())
    assert len(lines) == 2  # planets only
    assert len(lines[0].get_xdata()) == 300  # trail length
    assert lines[0].get_xdata()[-1] == pytest.approx(0.5 + 0.399)

    world.spill[:] = False
    poses2 = poses.copy()
    poses2[0, 2] = -0.6
    rec.poses.append(poses2.astype(np.float32))
    display.update(poses2, rec)
    assert display.image is image and display.outline is outline
    assert display.lines == lines
    assert len(ax.get_children()) == n_artists
    assert np.all(image.get_array()[..., 3] == 0)
    assert lines[1].get_xdata()[-1] == pytest.approx(-0.6)


def test_display_without_recorder_keeps_own_trail_and_checks_shapes():
    world, packing = make_world()
    fig = Figure()
    display = MissionDisplay(fig.add_subplot(), world, packing, trail_length=3)
    for k in range(5):
        display.update(np.array([[0.0, 0.1 * k], [0.0, 0.0], [0.0, 0.0]]))
    np.testing.assert_allclose(display.lines[0].get_xdata(), [0.2, 0.3, 0.4])
    with pytest.raises(ValueError, match="robots"):
        display.update(np.zeros((3, 4)))
    with pytest.raises(ValueError, match=r"\(3, N\)"):
        display.update(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="trail_length"):
        MissionDisplay(fig.add_subplot(), world, packing, trail_length=1)


def test_display_runs_inside_a_mission(monkeypatch):
    """The mission draws the display on a real Robotarium figure (Agg) every 10 steps."""
    calls = []
    original = MissionDisplay.update

    def spy(self, poses, recorder=None):
        original(self, poses, recorder)
        calls.append((len(self.lines), len(self.lines[0].get_xdata())))

    monkeypatch.setattr(MissionDisplay, "update", spy)
    res = run_local(scenario_config("sc2", n_robots=3, max_iterations=30), show_figure=True)
    assert res.summary["iterations"] == 30
    # updates at k = 0, 10, 20; two planet trails holding the recorded steps so far
    assert calls == [(2, 1), (2, 11), (2, 21)]


def test_fig6ab_colours_each_path_by_state(runs):
    res = runs[3]
    fig = plotting.fig6ab(res)
    ax_a, ax_b = fig.axes
    np.testing.assert_array_equal(ax_a.images[0].get_array()[..., 3] > 0, res.snapshots[0])
    modes = res.series["modes"]
    for i in (1, 2):
        # one line per state and planet, drawn exactly where the planet was in that state
        lines = ax_b.lines[1 + 5 * (i - 1) : 1 + 5 * (i - 1) + 4]
        for state, line in zip(plotting.STATE_COLOURS, lines, strict=True):
            drawn = np.isfinite(np.asarray(line.get_xdata(), float))
            np.testing.assert_array_equal(drawn, modes[:, i] == state)
    assert [t.get_text() for t in ax_b.get_legend().get_texts()] == [
        f"State {s}" for s in plotting.STATE_COLOURS
    ]
    with pytest.raises(ValueError, match="snapshot"):
        plotting.fig6ab(runs[2])
