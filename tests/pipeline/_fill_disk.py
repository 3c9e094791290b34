"""Run the swarmgen CLI with the disk filled up in the middle of its job.

    python _fill_disk.py BALLAST KEEP WHEN N -- swarmgen arguments...

After the job's N-th completed file (WHEN: ``shard`` = a shard recorded by the render
job, ``variant`` = a variant file recorded by the corrupt job, ``file`` = a file
written by an export), BALLAST is written until the filesystem is full and then cut
back so that KEEP bytes stay free: what another process filling the disk during a
long job looks like, at a point fixed in the job (the job's own checks, the exit status
and the printed message are the real CLI's; only the ballast is added).
"""

from __future__ import annotations

import errno
import os
import sys


def fill(path: str, keep: int) -> None:
    chunk = b"\0" * (1 << 20)
    with open(path, "wb", buffering=0) as f:
        try:
            while True:
                f.write(chunk)
        except OSError as e:
            if e.errno != errno.ENOSPC:
                raise
        size = f.seek(0, os.SEEK_END)
        f.truncate(max(0, size - keep))


def main() -> int:
    ballast, keep, when, n = sys.argv[1], int(sys.argv[2]), sys.argv[3], int(sys.argv[4])
    args = sys.argv[sys.argv.index("--") + 1:]
    done = 0

    def after(fn):
        def wrapped(*a, **kw):
            nonlocal done
            out = fn(*a, **kw)
            done += 1
            if done == n:
                fill(ballast, keep)
            return out
        return wrapped

    if when == "shard":
        from swarmgen.pipeline import render

        render.record_shard = after(render.record_shard)
    elif when == "variant":
        from swarmgen.pipeline import corrupt

        corrupt.record_variant = after(corrupt.record_variant)
    elif when == "file":
        from swarmgen.tools.export.target import ExportDir

        ExportDir.write = after(ExportDir.write)
    else:
        raise SystemExit(f"WHEN must be shard, variant or file, got {when!r}")
    from swarmgen.cli.main import main as cli

    return cli(args)


if __name__ == "__main__":
    sys.exit(main())
