"""What many test modules share: the CLI runner, the scene digest, a ray caster over a
scene's parts, the one form of a skip's reason, and the Makefile's pinned versions.

Skips: every skip says what the test needs and how to get it, in one form
(:func:`needs`: ``"needs <what>: <how>"``), through :func:`skip_unless`,
:func:`requires_module` or the markers built with :func:`requires`.
"""

from __future__ import annotations

import hashlib
import importlib.util
import re
from pathlib import Path

import numpy as np
import pytest

from swarmgen.tools.raycast import TriangleCaster

ROOT = Path(__file__).resolve().parents[1]


# --- skips -----------------------------------------------------------------------------

def needs(what: str, how: str) -> str:
    """The reason of a skip: ``"needs <what>: <how to get it, or why it is absent>"``."""
    return f"needs {what}: {how}"


def skip_unless(ok: bool, what: str, how: str) -> None:
    """Skip the running test (or module, at import) with :func:`needs` unless ``ok``."""
    if not ok:
        pytest.skip(needs(what, how), allow_module_level=True)


def requires(ok: bool, what: str, how: str):
    """A ``skipif`` marker for a test that needs ``what`` (reason: :func:`needs`)."""
    return pytest.mark.skipif(not ok, reason=needs(what, how))


def has_module(name: str) -> bool:
    return importlib.util.find_spec(name) is not None


def requires_module(name: str, how: str):
    """Import ``name`` or skip (reason: :func:`needs`); returns the module."""
    return pytest.importorskip(name, reason=needs(f"the {name} package", how))


# --- the CLI in process ----------------------------------------------------------------

def run_cli(capsys, *argv) -> tuple[int, str, str]:
    """``swarmgen ARGV`` through ``swarmgen.cli.main.main`` in this process:
    (exit status, stdout, stderr); argparse's SystemExit is an exit status too."""
    from swarmgen.cli.main import main

    try:
        rc = main([str(a) for a in argv])
    except SystemExit as e:
        rc = e.code
    out, err = capsys.readouterr()
    return rc, out, err


# --- scenes ----------------------------------------------------------------------------

def scene_digest(s, times=(0.0, 9.7)) -> str:
    """sha256 over every part (name, class and instance id, vertices, faces, uv, fine
    ids, texture key), the textures with their baked shadows, the bounds and the vehicle
    states at ``times`` (s): the scene, array for array (pure NumPy, so bit-stable)."""
    h = hashlib.sha256()
    for p in s.parts:
        h.update(p.name.encode())
        h.update(np.int64([p.class_id, p.instance_id]).tobytes())
        for a in (p.vertices, p.faces, p.uv, p.fine):
            h.update(np.ascontiguousarray(a).tobytes())
        h.update(p.texture.encode())
    for k in sorted(s.textures):
        h.update(s.textures[k].tobytes())
        h.update(s.shadowed_textures.get(k, np.zeros(0)).tobytes())
    h.update(s.bounds.tobytes())
    if s.traffic is not None:
        st = s.traffic.states(list(times))
        for k in sorted(st):
            h.update(st[k].tobytes())
    return h.hexdigest()


# Depth tolerance of a rendered depth against a ray cast: pyrender reads a 24-bit
# fixed-point depth buffer, one step of which is dz ~ z^2 / (near * 2^24), i.e. 0.3 mm at
# 50 m and 5 mm at 200 m; MuJoCo rasterises reversed z into a 32-bit float buffer
# (~2^-24 * z, far finer; see swarmgen.render.mujoco_backend), and float32 vertices /
# matrices add ~1e-5 relative to both.  1 cm + 0.1 % of depth is >= 10x the coarser
# (pyrender's) out to ~300 m yet catches a half-pixel shift of the principal point (a
# ground pixel's depth changes by several % per pixel in oblique views).
DEPTH_ABS_TOL, DEPTH_REL_TOL = 0.01, 1e-3


def depth_tolerance(depth):
    """Metres allowed between a rendered and a ray-cast depth of ``depth`` metres."""
    return DEPTH_ABS_TOL + DEPTH_REL_TOL * depth


class RayCaster(TriangleCaster):
    """Nearest hit of rays on all scene triangles (two-sided), in float64; one
    bounding box per scene part; ``class_id`` / ``instance_id`` per triangle."""

    def __init__(self, scene, chunk: int = 128, time: float | None = None):
        mesh = scene.merged(time)  # moving vehicles posed at ``time`` (None: t = 0)
        counts = np.array([len(p.faces) for p in scene.parts])  # merged() keeps part order
        verts = scene.part_vertices(time)
        super().__init__(np.asarray(mesh.triangles, np.float64), np.cumsum(counts) - counts, counts,
                         np.array([v.min(0) for v in verts]) - 1e-3, np.array([v.max(0) for v in verts]) + 1e-3,
                         chunk)
        self.class_id = np.asarray(mesh.face_attributes["class_id"])
        self.instance_id = np.asarray(mesh.face_attributes["instance_id"])


# --- the Makefile ----------------------------------------------------------------------

def makefile_var(name: str) -> str:
    """The value of ``NAME ?= value`` (or ``:=`` / ``=``) in the repository's Makefile:
    the versions it installs are written there once."""
    text = (ROOT / "Makefile").read_text()
    m = re.search(rf"^{re.escape(name)}\s*[?:]?=\s*(\S+)\s*$", text, re.MULTILINE)
    if m is None:
        raise KeyError(f"{name} is not set in {ROOT / 'Makefile'}")
    return m.group(1)


def leaf_parsers(parser=None, prefix=()):
    """(command words, parser) of every runnable ``swarmgen`` subcommand."""
    import argparse

    from swarmgen.cli.main import build_parser

    parser = parser or build_parser()
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield prefix, parser
        return
    for name, p in subs[0].choices.items():
        yield from leaf_parsers(p, prefix + (name,))
