"""swarmgen render --swarm: the swarm mode of the flight from the command line."""

import subprocess
import sys

from swarmgen.cli.main import build_parser, render_config


def test_swarm_flag_sets_the_mode_and_keeps_the_rest():
    args = build_parser().parse_args(["render", "--out", "x", "--swarm", "independent", "--drones", "4"])
    t = render_config(args).trajectory
    assert t.swarm.mode == "independent" and t.drones == 4
    default = render_config(build_parser().parse_args(["render", "--out", "x"])).trajectory
    assert default.swarm.mode == "grid"
    assert t.swarm == type(t.swarm)(mode="independent", **{k: v for k, v in vars(default.swarm).items()
                                                            if k != "mode"})


def test_unknown_swarm_mode_is_exit_2_listing_the_modes():
    r = subprocess.run([sys.executable, "-m", "swarmgen.cli.main", "render", "--out", "x", "--swarm", "flock"],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert "leader_follower" in r.stderr and "flock" in r.stderr
