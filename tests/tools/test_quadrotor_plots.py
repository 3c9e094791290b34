"""`swarmgen plot trajectory` / `plot sensors` on a quadrotor flight (issue 17), and the
one-line refusals on a kinematic dataset; inspect lists the flight's records."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from swarmgen.cli.main import main
from tests.pipeline._quadrotor import F, N, kinematic_dataset, quad_dataset  # noqa: F401


def run(capsys, *argv):
    try:
        rc = main([str(a) for a in argv])
    except SystemExit as e:
        rc = e.code
    out, err = capsys.readouterr()
    return rc, out, err


def test_plot_trajectory_of_a_quadrotor_flight(quad_dataset, kinematic_dataset, tmp_path, capsys):
    rc, out, err = run(capsys, "plot", "trajectory", quad_dataset, "--out", tmp_path / "q.png")
    assert rc == 0, err
    assert out.strip() == str(tmp_path / "q.png")
    q = Image.open(tmp_path / "q.png")
    rc, _, err = run(capsys, "plot", "trajectory", kinematic_dataset, "--out", tmp_path / "k.png")
    assert rc == 0, err
    k = Image.open(tmp_path / "k.png")
    assert q.size[1] > k.size[1]                       # the extra row: paths, error, attitude, wind
    assert np.asarray(q.convert("L")).std() > 10       # drawn, not blank


def test_plot_sensors_writes_the_figure(quad_dataset, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rc, out, err = run(capsys, "plot", "sensors", quad_dataset, "--drone", 2)
    assert rc == 0, err
    path = tmp_path / out.strip()
    assert path.name == "ds-sensors-d2.png" and Image.open(path).size == (1500, 1000)
    assert np.asarray(Image.open(path).convert("L")).std() > 10


@pytest.mark.parametrize("argv,message", [
    (["plot", "sensors", "{kin}"], "holds no sensor streams (trajectory.dynamics: kinematic"),
    (["plot", "sensors", "{quad}", "--drone", str(N)], f"drones 0..{N - 1}"),
])
def test_plot_sensors_refuses_cleanly(quad_dataset, kinematic_dataset, tmp_path, capsys, monkeypatch, argv, message):
    monkeypatch.chdir(tmp_path)
    rc, out, err = run(capsys, *[a.format(kin=kinematic_dataset, quad=quad_dataset) for a in argv])
    assert rc == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], err
    assert list(tmp_path.iterdir()) == []              # nothing written


def test_inspect_lists_the_flight_records(quad_dataset, kinematic_dataset, capsys):
    rc, out, _ = run(capsys, "inspect", quad_dataset, "--json", "--sample", "1")
    assert rc == 0
    fl = json.loads(out)["flight"]
    assert fl["dynamics"] == "quadrotor" and fl["records"] == ["world_from_body", "wind", "sensors"]
    assert fl["sensors"]["imu_hz"] == pytest.approx(200.0) and fl["sensors"]["gnss_hz"] == pytest.approx(10.0)
    assert fl["sensors"]["imu_samples"] == 589                 # 0 .. 2.94 s at 200 Hz (the flight's steps)
    rc, out, _ = run(capsys, "inspect", kinematic_dataset, "--json", "--sample", "1")
    assert json.loads(out)["flight"] == {"dynamics": "kinematic", "records": []}
