"""The documentation: every command of docs/quickstart.md runs as written (picked up
from its code blocks, so new lines are tested automatically), the generated CLI and
configuration references cover every command and key, and the mkdocs site builds."""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from tests.support import needs

ROOT = Path(__file__).resolve().parents[2]
QUICKSTART = ROOT / "docs" / "quickstart.md"
BIN = Path(sys.executable).parent
# setup lines the test cannot rerun in a scratch directory; each is checked instead
SETUP = {"make install": lambda: re.search(r"^install:", (ROOT / "Makefile").read_text(), re.MULTILINE),
         "source .venv/bin/activate": lambda: (BIN / "activate").exists() and (BIN / "swarmgen").exists()}
PICTURE = re.compile(r"\S+\.(png|gif|mp4)$")


def code_blocks(text: str) -> list[tuple[str, str]]:
    """(language, body) of every fenced code block."""
    return [(m[1], m[2]) for m in re.finditer(r"^```(\w*)\n(.*?)^```", text, re.MULTILINE | re.DOTALL)]


def shell_commands(text: str) -> list[str]:
    """Commands of the bash/sh/shell blocks: comments dropped, continuation lines joined."""
    cmds = []
    for lang, body in code_blocks(text):
        if lang not in ("bash", "sh", "shell", "console"):
            continue
        for line in body.replace("\\\n", " ").splitlines():
            line = line.strip().removeprefix("$ ")
            if line and not line.startswith("#"):
                cmds.append(line)
    return cmds


def test_code_block_parsing():
    text = "x\n```bash\n# c\nswarmgen a \\\n  --b 1\n$ swarmgen c\n```\n```python\nprint(1)\n```\n```text\nno\n```\n"
    assert shell_commands(text) == ["swarmgen a    --b 1", "swarmgen c"]
    assert code_blocks(text)[1] == ("python", "print(1)\n")


def test_every_quickstart_command_runs(tmp_path):
    text = QUICKSTART.read_text()
    cmds = shell_commands(text)
    assert any(c.startswith("swarmgen render") for c in cmds) and any(c.startswith("swarmgen preview") for c in cmds)
    env = dict(os.environ, PATH=f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}")
    ran = 0
    for cmd in cmds:
        if cmd in SETUP:
            assert SETUP[cmd](), f"quickstart setup line does not hold here: {cmd}"
            continue
        assert shlex.split(cmd)[0] == "swarmgen", f"quickstart command the test cannot run safely: {cmd!r}"
        r = subprocess.run(["bash", "-c", cmd], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, f"{cmd}\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}"
        last = r.stdout.strip().splitlines()[-1] if r.stdout.strip() else ""
        if PICTURE.fullmatch(last):  # picture commands print the path they wrote
            assert (tmp_path / last).stat().st_size > 0, cmd
        ran += 1
    for lang, body in code_blocks(text):
        if lang == "python":
            r = subprocess.run([sys.executable, "-c", body], cwd=tmp_path, env=env, capture_output=True, text=True,
                               timeout=300)
            assert r.returncode == 0, f"{body}\n{r.stderr[-3000:]}"
            ran += 1
    assert ran >= 10


def _hooks():
    spec = importlib.util.spec_from_file_location("docs_hooks", ROOT / "docs" / "hooks.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _all_commands(parser, path=()):
    import argparse

    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            for name, sub in a.choices.items():
                yield " ".join(path + (name,)), sub
                yield from _all_commands(sub, path + (name,))


def test_cli_reference_covers_every_command_and_option():
    from swarmgen.cli.main import build_parser

    text = _hooks().cli_reference()
    commands = list(_all_commands(build_parser()))
    assert {"render", "preview", "plot graph", "verify", "export"} <= {c for c, _ in commands}
    for name, sub in commands:
        assert f"`swarmgen {name}`" in text, name
        for a in sub._actions:
            if a.help == argparse.SUPPRESS:  # an older spelling: docs/cli.md lists those
                continue
            for opt in a.option_strings:
                if opt not in ("-h", "--help"):
                    assert f"`{opt}`" in text, (name, opt)


def test_config_reference_covers_every_key():
    from swarmgen.config import RenderConfig, SceneConfig, TrajectoryConfig

    text = _hooks().config_reference()

    def keys(cls):
        for f in dataclasses.fields(cls):
            yield f.name
            if dataclasses.is_dataclass(f.default_factory if f.default_factory is not dataclasses.MISSING else None):
                yield from keys(f.default_factory)

    for cls in (SceneConfig, TrajectoryConfig, RenderConfig):
        for k in keys(cls):
            assert f"| `{k}` |" in text, (cls.__name__, k)
    assert "| `fov` | float | `90.0` |" in text  # a hand-checked default


def test_mkdocs_site_builds(tmp_path):
    if importlib.util.find_spec("mkdocs") is None:
        pytest.skip(needs("mkdocs", "pip install -e '.[docs]', or `make docs`"))
    r = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(ROOT / "mkdocs.yml"),
                        "-d", str(tmp_path / "site")], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    cli = (tmp_path / "site" / "cli" / "index.html").read_text()
    assert "swarmgen plot corruptions" in cli and "swarmgen:cli-reference" not in cli
    assert "ground_texture_resolution" in (tmp_path / "site" / "configuration" / "index.html").read_text()
