"""Shared campaign fixtures: the tiny campaign (campaigns/tiny.yaml) rendered once with
the local executor."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.campaign._helpers import TINY


@pytest.fixture(scope="session")
def tiny_spec():
    from swarmgen.campaign import load_campaign

    return load_campaign(TINY)


@pytest.fixture(scope="session")
def tiny_local(tmp_path_factory, tiny_spec, gl_platform) -> Path:
    """The tiny campaign rendered with the local executor (2 worker processes)."""
    from swarmgen.campaign import run_campaign

    out = tmp_path_factory.mktemp("tiny") / "local"
    s = run_campaign(tiny_spec, out, executor="local", workers=2, progress=False)
    assert (s.runs_complete, s.runs_total, s.views) == (4, 4, 56)
    return out
