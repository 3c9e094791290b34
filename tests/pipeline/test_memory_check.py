"""The render job's memory check reads the memory a shard can get (MemAvailable).

``available_memory`` parses /proc/meminfo's ``MemAvailable`` (page cache included),
falls back to ``MemFree + Buffers + Cached`` on kernels without the field and to
``sysconf`` elsewhere; ``check_memory`` refuses a shard that would not fit, in one line.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

from swarmgen.config import CameraConfig, DatasetConfig, RenderConfig, SwarmgenError, TrajectoryConfig
from swarmgen.pipeline import render as job

MEMINFO = """MemTotal:       16000000 kB
MemFree:          500000 kB
MemAvailable:    9000000 kB
Buffers:          100000 kB
Cached:          7000000 kB
SwapCached:            0 kB
HugePages_Total:       0
"""


def test_mem_available_is_read_not_mem_free(tmp_path):
    p = tmp_path / "meminfo"
    p.write_text(MEMINFO)
    assert job.available_memory(str(p)) == 9000000 * 1024


def test_a_kernel_without_mem_available_counts_free_buffers_and_cache(tmp_path):
    p = tmp_path / "meminfo"
    p.write_text(re.sub(r"MemAvailable:.*\n", "", MEMINFO))
    assert job.available_memory(str(p)) == (500000 + 100000 + 7000000) * 1024


def test_no_meminfo_falls_back_to_sysconf(tmp_path):
    try:
        want = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_AVPHYS_PAGES")
    except (ValueError, OSError):
        want = None
    assert job.available_memory(str(tmp_path / "absent")) == want


@pytest.mark.skipif(not Path("/proc/meminfo").exists(), reason="no /proc/meminfo: not Linux")
def test_on_linux_it_is_the_kernel_s_mem_available():
    text = Path("/proc/meminfo").read_text()
    want = int(re.search(r"^MemAvailable:\s+(\d+) kB$", text, re.M)[1]) * 1024
    got = job.available_memory()
    assert abs(got - want) <= 0.05 * want  # memory moves between the two reads


def test_check_memory_refuses_in_one_line_what_does_not_fit(tmp_path, monkeypatch):
    monkeypatch.setattr(job, "available_memory", lambda: 2 * 10**9)
    cam = CameraConfig(width=1024, height=1024)
    big = DatasetConfig(trajectory=TrajectoryConfig(drones=16, frames=50, camera=cam),
                        render=RenderConfig(frames_per_shard=50))
    with pytest.raises(SwarmgenError) as e:
        job.check_memory(big, 2)
    msg = str(e.value)
    assert "\n" not in msg and "2.0 GB is available" in msg and "--frames-per-shard" in msg
    need = 2.2 * 1024 * 1024 * 10 * 16 * 50 * 2  # 10 bytes per pixel (rgb, depth, ids), 2 workers
    assert f"~{need / 1e9:.1f} GB" in msg
    small = DatasetConfig(trajectory=TrajectoryConfig(drones=4, frames=6, camera=CameraConfig(width=48, height=40)))
    job.check_memory(small, 2)  # fits
    monkeypatch.setattr(job, "available_memory", lambda: None)  # a platform that does not say: no refusal
    job.check_memory(big, 2)
