"""Figures from real RunResults (plotting) and the live mission display (display)."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from types import SimpleNamespace

import matplotlib.colors
import numpy as np
import pytest
from matplotlib.figure import Figure

from rps_pivot.mission.display import (
    STATE_COLOURS,
    STATE_NAMES,
    MissionDisplay,
    robot_colours,
    spill_rgba,
)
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
    # outline + pivot path + per planet (start, end) + pivot marker; planet paths are collections
    return 1 + 1 + 2 * (n_robots - 1) + 1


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
    assert len(fig.legends) == 1
    # robots labelled with their index in the config: the pivot is robot 0
    assert sorted(t.get_text() for t in fig.axes[1].texts) == ["0", "1", "2"]


def test_paths_are_coloured_by_state_and_join_up(runs):
    res = runs[3]
    fig = Figure()
    ax = fig.add_subplot()
    handles = plotting.draw_trajectories(ax, res)
    poses, modes = res.series["poses"], res.series["modes"]
    for i, coll in zip((1, 2), ax.collections, strict=True):
        pieces = coll.get_segments()
        path = np.concatenate([pieces[0]] + [p[1:] for p in pieces[1:]])
        np.testing.assert_allclose(path, poses[:, :2, i], rtol=0, atol=1e-6)  # nothing lost
        runs_of_modes = [
            int(m) for m in modes[np.r_[0, np.flatnonzero(np.diff(modes[:, i])) + 1], i]
        ]
        assert len(pieces) == len(runs_of_modes)
        expected = [matplotlib.colors.to_rgba(STATE_COLOURS[m]) for m in runs_of_modes]
        np.testing.assert_allclose(coll.get_colors(), expected)
    labels = [h.get_label() for h in handles]
    seen = sorted({int(m) for m in np.unique(modes[:, 1:])})
    assert [STATE_NAMES[m] for m in seen] == [lab for lab in labels if lab.startswith("State")]
    assert "pivot (robot 0)" in labels and "packing (circle)" in labels
    # the spill at the start and the spill left at the end (always stored)
    last = poses.shape[0] - 1
    assert sorted(res.snapshots) == [0, 100, 200, last]
    assert ["spill at k = 0", f"spill left at k = {last}"] == labels[:2]
    assert len(ax.images) == 2
    np.testing.assert_array_equal(ax.images[1].get_array()[..., 3] > 0, res.snapshots[last])


def test_run_figures_name_the_run_and_fit_the_arena(runs, tmp_path):
    res = dataclasses.replace(runs[3], summary={**runs[3].summary, "preset": "sc2"})
    fig = plotting.trajectories_figure(res)
    (ax,) = fig.axes
    assert ax.get_title().startswith("sc2: circle packing, N = 3 (pivot + 2), cbf, seed 0")
    assert ax.get_legend() is not None
    testbed = dataclasses.replace(res, config={**res.config, "arena": "testbed"})
    w, h = plotting.trajectories_figure(testbed).get_size_inches()
    assert w / h > 1.6 * 5.0 / 5.0 and h == 5.0  # 3.2 m x 2 m: wider than the square arena
    area = plotting.plot_area([with_k_stop(res, 50)], ["A"], title=plotting.run_title(res))
    labels = [t.get_text() for t in area.axes[0].get_legend().get_texts()]
    assert labels[0] == "A" and "1% of A(0)" in labels
    assert any(lab.startswith("k_stop = 50") for lab in labels)
    assert area.axes[0].get_title().startswith("sc2:")


def test_obstacles_appear_at_their_iteration_and_faults_are_marked(runs):
    res = runs[3]
    config = {
        **res.config,
        "obstacles": [{"start": 150, "segments": [[[0.2, 0.2], [0.4, 0.4]]]}],
        "faults": [{"kind": "coverage", "robot": 2, "start": 50, "end": 120}],
    }
    res = dataclasses.replace(res, config=config)
    for upto, walls in ((100, 0), (200, 1)):
        ax = Figure().add_subplot()
        labels = [h.get_label() for h in plotting.draw_trajectories(ax, res, upto=upto)]
        assert sum(lab == "obstacle (from k = 150)" for lab in labels) == walls
        (fault,) = [h for h in ax.lines if h.get_label().startswith("robot 2 cannot clean")]
        assert fault.get_label() == "robot 2 cannot clean (k = 50..119)"
        np.testing.assert_allclose(
            fault.get_xdata(), res.series["poses"][50 : min(upto, 119) + 1, 0, 2]
        )


def test_fig4_rejects_more_than_four(runs):
    with pytest.raises(ValueError, match="1 to 4"):
        plotting.fig4_trajectories({f"s{i}": runs[3] for i in range(5)})


def test_fig5_picks_nearest_snapshot_and_draws_it(runs):
    res = runs[3]
    fig = plotting.fig5_snapshots(res, [0, 140, 240])
    assert [ax.get_title() for ax in fig.axes] == ["k = 0", "k = 100", "k = 200"]
    ax = fig.axes[2]
    image = ax.images[-1].get_array()
    np.testing.assert_array_equal(image[..., 3] > 0, res.snapshots[200])
    # trajectories stop at the snapshot
    assert len(ax.lines[1].get_xdata()) == 201  # the pivot's path


def test_fig5_needs_snapshots(runs):
    with pytest.raises(ValueError, match="snapshot"):
        plotting.fig5_snapshots(dataclasses.replace(runs[2], snapshots={}), [0])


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
    from robotarium_shim._sim.figure import robot_colormap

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


def test_fig6ab_shows_the_start_and_the_paths_by_state(runs):
    res = runs[3]
    fig = plotting.fig6ab(res)
    ax_a, ax_b = fig.axes
    poses, modes = res.series["poses"], res.series["modes"]
    # (a) the start: each planet's path has only its first point, the spill at k = 0
    for i, coll in zip((1, 2), ax_a.collections, strict=True):
        np.testing.assert_allclose(
            np.concatenate(coll.get_segments()), poses[:1, :2, i], rtol=0, atol=1e-6
        )
    np.testing.assert_array_equal(ax_a.images[0].get_array()[..., 3] > 0, res.snapshots[0])
    # (b) the whole run, its legend naming every state the planets were in
    for i, coll in zip((1, 2), ax_b.collections, strict=True):
        pieces = coll.get_segments()
        path = np.concatenate([pieces[0]] + [p[1:] for p in pieces[1:]])
        np.testing.assert_allclose(path, poses[:, :2, i], rtol=0, atol=1e-6)
    seen = sorted({int(m) for m in np.unique(modes[:, 1:])})
    labels = [t.get_text() for t in ax_b.get_legend().get_texts()]
    assert [STATE_NAMES[m] for m in seen] == [lab for lab in labels if lab.startswith("State")]
    with pytest.raises(ValueError, match="snapshot"):
        plotting.fig6ab(dataclasses.replace(res, snapshots={}))
