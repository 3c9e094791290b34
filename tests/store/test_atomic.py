"""atomic_write / write_text_atomic / clean_stale_temps / DirLock."""

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

from swarmgen.config import SwarmgenError  # noqa: E402
from swarmgen.store import DatasetLockedError, DirLock, atomic_write, clean_stale_temps, write_text_atomic  # noqa: E402


def spawn(code: str) -> subprocess.Popen:
    """Start a Python child running ``code`` with the repo importable; stdout is a pipe."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, "-c", textwrap.dedent(code)], stdout=subprocess.PIPE, text=True, env=env)


def wait_line(proc: subprocess.Popen, expected: str) -> None:
    line = proc.stdout.readline().strip()
    assert line == expected, f"child said {line!r}"


def test_atomic_write_publishes_complete_file(tmp_path):
    final = tmp_path / "out.bin"
    with atomic_write(final) as tmp:
        assert tmp.parent == tmp_path and tmp.name.startswith(".out.bin.tmp-")
        tmp.write_bytes(b"hello")
        assert not final.exists()
    assert final.read_bytes() == b"hello"
    assert [p.name for p in tmp_path.iterdir()] == ["out.bin"]


def test_atomic_write_exception_leaves_nothing_and_keeps_old(tmp_path):
    final = tmp_path / "out.bin"
    with pytest.raises(RuntimeError):
        with atomic_write(final) as tmp:
            tmp.write_bytes(b"partial")
            raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []
    final.write_bytes(b"old")
    with pytest.raises(KeyboardInterrupt):
        with atomic_write(final) as tmp:
            tmp.write_bytes(b"new")
            raise KeyboardInterrupt
    assert final.read_bytes() == b"old" and len(list(tmp_path.iterdir())) == 1


def test_atomic_write_body_must_create_file(tmp_path):
    with pytest.raises(FileNotFoundError):
        with atomic_write(tmp_path / "x"):
            pass
    assert list(tmp_path.iterdir()) == []


def test_write_text_atomic(tmp_path):
    write_text_atomic(tmp_path / "a.json", "{\"é\": 1}\n")
    write_text_atomic(tmp_path / "a.json", "second")
    assert (tmp_path / "a.json").read_text(encoding="utf-8") == "second"
    assert len(list(tmp_path.iterdir())) == 1


def test_sigkill_inside_atomic_write_leaves_no_final_file(tmp_path):
    final = tmp_path / "shard.h5"
    proc = spawn(f"""
        import sys, time
        from swarmgen.store import atomic_write
        with atomic_write({str(final)!r}) as tmp:
            with open(tmp, "wb") as f:
                f.write(b"x" * 1000)
                f.flush()
                print("ready", flush=True)
                time.sleep(60)
    """)
    try:
        wait_line(proc, "ready")
        os.kill(proc.pid, signal.SIGKILL)
        assert proc.wait(10) == -signal.SIGKILL
    finally:
        proc.kill()
    assert not final.exists()
    temps = list(tmp_path.iterdir())
    assert len(temps) == 1 and f".shard.h5.tmp-{proc.pid}-" in temps[0].name
    # a live writer's temp (ours) survives cleaning; the dead child's does not
    live = tmp_path / f".other.tmp-{os.getpid()}-abcd1234"
    live.write_bytes(b"")
    # a temp written by another host on shared storage: its pid means nothing here
    foreign = tmp_path / f".x.h5.tmp-{proc.pid}-abcd1234.0badf00d"
    foreign.write_bytes(b"")
    (tmp_path / "unrelated.txt").write_text("keep")
    assert clean_stale_temps(tmp_path) == temps
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([live.name, foreign.name, "unrelated.txt"])


def test_dirlock_in_process(tmp_path):
    with DirLock(tmp_path) as lock:
        assert lock.locked and (tmp_path / ".swarmgen.lock").exists()
        with pytest.raises(DatasetLockedError):
            DirLock(tmp_path, blocking=False).acquire()
        with pytest.raises(RuntimeError):
            lock.acquire()
    assert not lock.locked
    with DirLock(tmp_path, blocking=False):
        pass


def test_dirlock_excludes_second_process(tmp_path):
    proc = spawn(f"""
        import time
        from swarmgen.store import DirLock
        with DirLock({str(tmp_path)!r}):
            print("locked", flush=True)
            time.sleep(60)
    """)
    try:
        wait_line(proc, "locked")
        with pytest.raises(DatasetLockedError) as e:
            DirLock(tmp_path, blocking=False).acquire()
        msg = str(e.value)
        assert isinstance(e.value, SwarmgenError) and str(tmp_path) in msg and f"pid {proc.pid}" in msg
        t0 = time.monotonic()
        with pytest.raises(DatasetLockedError):
            DirLock(tmp_path, timeout=0.3).acquire()
        assert time.monotonic() - t0 >= 0.3
        os.kill(proc.pid, signal.SIGKILL)  # the kernel releases a dead holder's lock
        proc.wait(10)
        with DirLock(tmp_path, timeout=10):
            pass
    finally:
        proc.kill()
        proc.wait()


def test_dirlock_blocking_waits_for_release(tmp_path):
    proc = spawn(f"""
        import time
        from swarmgen.store import DirLock
        with DirLock({str(tmp_path)!r}):
            print("locked", flush=True)
            time.sleep(0.5)
    """)
    try:
        wait_line(proc, "locked")
        t0 = time.monotonic()
        with DirLock(tmp_path):
            waited = time.monotonic() - t0
        assert waited > 0.2
    finally:
        proc.wait(10)
