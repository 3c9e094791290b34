"""``swarmgen export`` of a hostile dataset: exit status 2, one line on stderr naming
the file (no traceback), and nothing half-written in OUT.

Nothing half-written means: no temporary file, no completion marker saying complete,
and every file under OUT whole (each is renamed into place when complete).  A file
that is refused on open (not this dataset's shard, a dataset against the format) is
refused before anything is written: OUT is absent or empty.  The export runs in a
forked child (tests/hostile/isolate.py), so that a crash fails the test.
"""

from __future__ import annotations

import contextlib
import io
import json

import numpy as np
import pytest
from PIL import Image

from tests.hostile.isolate import in_child
from tests.hostile.mutations import MUTATIONS

EXPORTED = [m for m in MUTATIONS if m.layer is not None or m.check == "spec"]
BEFORE_WRITING = ("file", "spec")  # refused when the shards are opened, before any output


def export(root, out, result) -> None:
    """``swarmgen export ROOT --format png --out OUT``; writes (rc, stdout, stderr) to ``result``."""
    from swarmgen.cli.main import main

    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        try:
            rc = main(["export", str(root), "--format", "png", "--out", str(out), "--no-progress"])
        except SystemExit as e:
            rc = e.code
    result.write_text(json.dumps([rc, stdout.getvalue(), stderr.getvalue()]))


def files_whole(out) -> None:
    for p in out.rglob("*"):
        if p.suffix == ".png":
            with Image.open(p) as im:
                im.load()
        elif p.suffix == ".npy":
            np.load(p)


@pytest.mark.parametrize("mutation", EXPORTED, ids=str)
def test_export_refuses_it(hostile, tmp_path, mutation):
    root, path = hostile(mutation, resign=True)
    out, result = tmp_path / "out", tmp_path / "result.json"
    kind, msg = in_child(export, root, out, result)
    assert kind is None, f"export raised {kind}: {msg}"
    rc, stdout, stderr = json.loads(result.read_text())
    assert rc == 2, (rc, stdout, stderr)
    assert stderr.startswith(f"swarmgen: error: {path}: ") and stderr.count("\n") == 1, stderr
    assert "Traceback" not in stderr
    if out.exists():
        names = [p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()]
        assert not [n for n in names if ".tmp-" in n], names  # swarmgen.store.atomic's temporaries
        marker = out / ".swarmgen-export.json"
        assert not marker.exists() or not json.loads(marker.read_text())["complete"]
        files_whole(out)
        if mutation.layer in BEFORE_WRITING or mutation.check == "spec":
            assert not names, f"refused on open but wrote {len(names)} file(s) first: {names[:3]}"


def test_the_valid_dataset_exports(valid_dataset, tmp_path):
    out, result = tmp_path / "out", tmp_path / "result.json"
    assert in_child(export, valid_dataset, out, result) == (None, "")
    rc, stdout, stderr = json.loads(result.read_text())
    assert rc == 0 and stdout.startswith(f"wrote {out} (png)"), (rc, stdout, stderr)
