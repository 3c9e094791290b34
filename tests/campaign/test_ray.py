"""The Ray executor on real local Ray instances (one shared by the module's in-process tests):
the same arrays as the local executor, a worker process killed mid-task is retried to a
complete campaign, and Ctrl-C of the command stops it cleanly for a rerun to finish."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import psutil
import pytest
import ray
import yaml

from swarmgen.campaign import load_runs, run_campaign
from swarmgen.campaign.executors import _connect
from swarmgen.store import verify_shards
from tests.campaign._helpers import ROOT, TINY, assert_same_campaign_arrays


@pytest.fixture(scope="module")
def ray_instance(gl_platform):
    """A local Ray instance with 2 CPUs, started the way `--executor ray` starts one."""
    assert not ray.is_initialized()
    assert _connect(None, 2)
    yield
    ray.shutdown()


def test_ray_executor_gives_the_arrays_of_the_local_executor(ray_instance, tiny_local, tiny_spec, tmp_path):
    out = tmp_path / "ray"
    s = run_campaign(tiny_spec, out, executor="ray", progress=False)
    assert (s.runs_complete, s.shards_rendered, s.views) == (4, 8, 56)
    assert ray.is_initialized()  # a Ray it did not start is left running
    assert assert_same_campaign_arrays(tiny_local, out) == 8 * (10 + 8)  # 8 shards x (10 + 8 vehicle-table arrays), all equal
    assert all(r.complete and verify_shards(r.path) == [] for r in load_runs(out))


def _render_task_workers() -> list[psutil.Process]:
    """Ray worker processes executing a render task now (Ray titles them ray::<task>)."""
    found = []
    for p in psutil.process_iter(["cmdline"]):
        cmd = " ".join(p.info["cmdline"] or [])
        if cmd.startswith("ray::render_shard_task"):
            found.append(p)
    return found


def test_a_worker_killed_mid_task_is_retried_and_every_shard_is_intact(ray_instance, tiny_local, tiny_spec,
                                                                       tmp_path):
    out = tmp_path / "killed"
    result: dict = {}

    def run():
        try:
            result["summary"] = run_campaign(tiny_spec, out, executor="ray", progress=False)
        except BaseException as e:  # reported by the assertion below
            result["error"] = e

    t = threading.Thread(target=run)
    t.start()
    victim = None
    deadline = time.time() + 120
    while victim is None and time.time() < deadline and t.is_alive():
        busy = _render_task_workers()
        if busy:
            victim = busy[0]
            os.kill(victim.pid, signal.SIGKILL)
        else:
            time.sleep(0.005)
    t.join(timeout=300)
    assert victim is not None, "no render task was seen running"
    assert not psutil.pid_exists(victim.pid) or victim.status() == psutil.STATUS_ZOMBIE
    assert "error" not in result, result.get("error")
    s = result["summary"]
    assert (s.runs_complete, s.runs_total) == (4, 4)
    runs = load_runs(out)
    assert all(r.complete for r in runs)
    for r in runs:  # every shard's sha256 matches its manifest
        assert verify_shards(r.path) == []
    assert not list(out.rglob(".*.tmp-*")) and not list(out.rglob(".*.claim"))
    assert assert_same_campaign_arrays(tiny_local, out) == 8 * (10 + 8)  # 8 shards x (10 + 8 vehicle-table arrays)


def test_ctrl_c_stops_a_ray_campaign_in_one_line_and_a_rerun_finishes_it(tmp_path):
    """SIGINT to the command's process group (a terminal's Ctrl-C) while Ray renders: exit
    130 with one line, no temp files, finished shards kept; the rerun renders the rest."""
    d = yaml.safe_load(TINY.read_text())
    d["base"]["frames"] = 40  # 20 shards per run, 80 in all
    camp, out = tmp_path / "c.yaml", tmp_path / "out"
    camp.write_text(yaml.safe_dump(d))
    cmd = [sys.executable, "-m", "swarmgen.cli.main", "campaign", "run", str(camp), "--out", str(out),
           "--executor", "ray", "--workers", "2", "--no-progress"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.time() + 120
    while time.time() < deadline and len(list(out.glob("runs/*/shard-*.h5"))) < 3:
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    err = err.decode()
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1].startswith("swarmgen: interrupted") and "Traceback" not in err
    done = sorted(out.glob("runs/*/shard-*.h5"))
    assert 3 <= len(done) < 80 and not list(out.rglob(".*.tmp-*"))
    stamps = {p: p.stat().st_mtime_ns for p in done}
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    drones = {p: int(p.parent.name.split("-")[0].removeprefix("drones")) for p in done}
    assert int(res.stdout.split(" views in ")[0].split()[-1]) == 40 * (3 + 4) * 2 - sum(2 * n for n in drones.values())
    assert all(p.stat().st_mtime_ns == ns for p, ns in stamps.items())
    assert all(r.complete and verify_shards(r.path) == [] for r in load_runs(out))
