"""reproduce: a tiny end-to-end report whose links all resolve; the GIF writer; CLI errors."""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from rps_pivot import cli
from rps_pivot.model.metrics import RunResult
from rps_pivot.studies import reproduce
from rps_pivot.studies.animation import frame_iterations, write_gif
from rps_pivot.studies.scenarios import PRESETS, TABLE_I

LINK = re.compile(r"\]\(([^)\s]+)\)")


@pytest.fixture(scope="module")
def tiny_report(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("repro") / "out"
    path = reproduce.reproduce(
        out,
        seeds=[0],
        jobs=1,
        max_iterations=50,
        sc1_shapes=("circle",),
        sc2_sizes=(2, 16),
        extras=False,
        gif_frames=6,
    )
    assert path == out / "REPORT.md"
    return out


def test_every_link_of_the_report_exists(tiny_report):
    text = (tiny_report / "REPORT.md").read_text()
    links = LINK.findall(text)
    expected = {
        "table1.md",
        "table1.csv",
        "figures/fig4_shapes.png",
        "figures/fig5_snapshots.png",
        "figures/fig7_team_sizes.png",
        "figures/fig9abc.png",
        "animations/sc1.gif",
        "safety/safety.md",
        "safety/safety.csv",
        "safety/min_distance.png",
    }
    assert expected <= set(links)
    for link in links:
        target = tiny_report / link
        assert target.is_file() and target.stat().st_size > 0, link
    # nothing staged is left next to the output folder
    assert [p.name for p in tiny_report.parent.iterdir()] == ["out"]
    for opt in reproduce.OPTIONAL_FIGURES:
        assert f"{opt.title}: not available in this version" in text
    # both profiles' Table I, each with its one line of extensions
    for line in reproduce.PROFILE_LINES.values():
        assert line in text
    assert text.count("area-rate bound") >= 2


def test_table1_matches_records(tiny_report):
    records = [json.loads(p.read_text()) for p in (tiny_report / "runs").glob("*.json")]
    # (shapes + sizes) x modes, one seed, and the sizes in the paper profile (cbf)
    assert len(records) == (1 + 2) * len(reproduce.compare.MODES) + 2
    with (tiny_report / "table1.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [(r["profile"], int(r["n_robots"])) for r in rows] == [
        ("paper", 2),
        ("paper", 16),
        ("improved", 2),
        ("improved", 16),
    ]
    for row in rows:
        n = int(row["n_robots"])
        label = f"sc2-n{n}" if row["profile"] == "improved" else f"sc2-n{n}-paper"
        (rec,) = [r for r in records if r["case"] == label and r["safety"] == "cbf"]
        assert rec["config"]["profile"] == row["profile"]
        assert int(row["completed_n"]) == int(rec["summary"]["completed"])
        bound = 0.99 * rec["summary"]["a0"] / ((n - 1) * 0.075 * 0.33 * 0.033)
        assert float(row["bound_k_stop"]) == pytest.approx(bound, rel=1e-9)
        assert int(row["paper_k_stop"]) == TABLE_I[n]["k_stop"]
        assert float(row["paper_distance"]) == TABLE_I[n]["distance"]
        k_stop = rec["summary"]["k_stop"]
        assert int(row["k_stop_n"]) == (k_stop is not None)
        if k_stop is not None:
            assert float(row["k_stop_mean"]) == k_stop
            assert float(row["distance_to_k_stop_mean"]) == pytest.approx(
                rec["summary"]["distance_to_k_stop"], rel=1e-12
            )
        else:
            assert row["k_stop_mean"] == "" and row["distance_to_k_stop_n"] == "0"


def test_gif_of_the_report_has_the_requested_frames(tiny_report):
    with Image.open(tiny_report / "animations" / "sc1.gif") as im:
        assert im.format == "GIF" and im.n_frames == 6


def _synthetic(k: int, n: int = 3) -> RunResult:
    rng = np.random.default_rng(7)
    t = np.linspace(0, 2 * np.pi, k)
    poses = np.zeros((k, 3, n))
    for i in range(1, n):
        poses[:, 0, i] = 0.5 * i * np.cos(t + i)
        poses[:, 1, i] = 0.5 * i * np.sin(t + i)
    poses[:, 2] = rng.uniform(-np.pi, np.pi, size=(k, n))
    spill = np.ones((30, 30), bool)
    snaps = {0: spill, k // 2: np.tril(spill)}
    config = {
        "shape": "circle",
        "packing_radius": 1.0,
        "packing_heading": 0.0,
        "arena": "paper",
        "n_robots": n,
        "safety": "cbf",
    }
    return RunResult(config, {}, {"poses": poses}, [], snaps)


@pytest.mark.parametrize(("steps", "max_frames", "frames"), [(40, 12, 12), (5, 12, 5)])
def test_write_gif_frame_count(tmp_path, steps, max_frames, frames):
    path, n = write_gif(_synthetic(steps), tmp_path / "a.gif", max_frames=max_frames, dpi=30)
    assert n == frames
    with Image.open(path) as im:
        assert im.format == "GIF" and im.n_frames == frames
        assert im.size[0] > 0
    assert [p.name for p in tmp_path.iterdir()] == ["a.gif"]


def test_frame_iterations():
    ks = frame_iterations(1000, 7)
    assert ks[0] == 0 and ks[-1] == 999 and ks.size == 7 and np.all(np.diff(ks) > 0)
    assert frame_iterations(3, 10).tolist() == [0, 1, 2]
    with pytest.raises(ValueError, match="max_frames"):
        frame_iterations(10, 0)
    with pytest.raises(ValueError, match="n_steps"):
        frame_iterations(0, 5)


def test_write_gif_bad_input(tmp_path):
    with pytest.raises(ValueError, match=r"\.gif"):
        write_gif(_synthetic(5), tmp_path / "a.png")
    empty = RunResult(_synthetic(5).config, {}, {"poses": np.zeros((0, 3, 3))})
    with pytest.raises(ValueError, match="poses"):
        write_gif(empty, tmp_path / "a.gif")
    with pytest.raises(ValueError, match=r"^cannot write GIF '/proc/x\.gif': "):
        write_gif(_synthetic(5), "/proc/x.gif")  # names the file asked for, not a temporary
    with pytest.raises(ValueError, match="trail must be an integer >= 1 or None, got 0"):
        write_gif(_synthetic(5), tmp_path / "a.gif", trail=0)
    assert list(tmp_path.iterdir()) == []


def test_optional_figures_follow_this_version():
    extras = reproduce.available_extras()
    assert extras == [k for k in ("situation2", "sc3", "sc4", "sc5") if k in PRESETS]
    assert reproduce._single_result_function(lambda result: result)
    assert reproduce._single_result_function(lambda result, ks=(1,): result)
    assert not reproduce._single_result_function(lambda a, b: a)


def test_bad_inputs(tmp_path):
    with pytest.raises(ValueError, match="1 to 4 shapes"):
        reproduce.reproduce(tmp_path / "o", sc1_shapes=())
    with pytest.raises(ValueError, match="team size"):
        reproduce.reproduce(tmp_path / "o", sc2_sizes=())
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "argv",
    [
        ["reproduce", "--out", "X", "--seeds", "0"],
        ["reproduce", "--out", "X", "--unknown"],
        ["reproduce", "--seeds", "2"],  # --out is required
    ],
)
def test_cli_bad_input_is_one_line_exit_2(capsys, tmp_path, monkeypatch, argv):
    monkeypatch.chdir(tmp_path)
    rc = cli.main(argv)
    out, err = capsys.readouterr()
    assert rc == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and err.startswith("rps-pivot: error:")
    assert list(tmp_path.iterdir()) == []
