"""`swarmgen plot trajectory` / `plot sensors` on a quadrotor flight, and the
one-line refusals on a kinematic dataset; inspect lists the flight's records."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from tests.pipeline._quadrotor import F, N, kinematic_dataset, quad_dataset  # noqa: F401
from tests.support import run_cli as run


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


def test_commanded_path_is_what_the_drones_tracked(quad_dataset):
    """The plot's commanded positions (the slot reference on the physical clock) against
    the stored body positions: the tracking error of a controlled flight in 4 m/s wind
    with moderate turbulence (issue bound 1.5 m RMS at 5 m/s), not the metres a wrong
    clock or seed would give."""
    from swarmgen.config import TrajectoryConfig, from_dict
    from swarmgen.store import load_manifest
    from swarmgen.tools.plots.sensors import read_flight
    from swarmgen.tools.plots.trajectory import commanded_positions

    m = load_manifest(quad_dataset)
    traj = from_dict(TrajectoryConfig, m.config["trajectory"], "trajectory")
    fl = read_flight(quad_dataset)
    cmd = commanded_positions(fl["time"], traj, m.seed)
    err = np.linalg.norm(fl["world_from_body"][..., :3, 3] - cmd, axis=-1)
    assert cmd.shape == (F, N, 3)
    assert err[0].max() < 1e-9                                   # starts on its slot
    assert 1e-3 < np.sqrt(np.mean(err ** 2)) < 1.5
    wrong_clock = commanded_positions(fl["time"] * 3, traj, m.seed)
    assert np.sqrt(np.mean(np.linalg.norm(fl["world_from_body"][..., :3, 3] - wrong_clock, axis=-1) ** 2)) > 3
