"""Every ``swarmgen`` command line the docs show parses, with the options ``--help`` shows;
every form they ever showed either runs as its current spelling or is refused with one
line naming it (docs/cli.md, "Older spellings")."""

from __future__ import annotations

import argparse
import itertools
import re
import shlex
from pathlib import Path

import pytest

from swarmgen.cli.main import build_parser, main

ROOT = Path(__file__).resolve().parents[2]
# the pages that are the CLI's contract: each line must use the current spellings only
CONTRACT = ("README.md", "docs/cli.md", "docs/quickstart.md")
PAGES = CONTRACT + tuple(sorted(str(p.relative_to(ROOT)) for p in (ROOT / "docs").glob("*.md")
                                if str(p.relative_to(ROOT)) not in CONTRACT))
COMMAND = re.compile(r"^(?:\$ )?(?:\.venv/bin/|\$\(VENV\)/bin/)?swarmgen ([a-z].*)$")
INLINE = re.compile(r"`(?:\.venv/bin/)?swarmgen ([a-z][^`]*)`")
# docs/cli.md's section of older spellings: checked by test_every_form_the_docs_ever_showed
OLDER = re.compile(r"^## Older spellings.*?(?=^## )", re.MULTILINE | re.DOTALL)


def command_lines(text: str, inline: bool = True) -> list[str]:
    """The argument strings of every ``swarmgen ...`` line of a code block (fenced or indented)
    and (``inline``) every inline `swarmgen ...` span; comments dropped, continuation lines
    joined.  Prose names of a command (`swarmgen verify`) are left to the caller."""
    text = OLDER.sub("", text)
    out = []
    in_fence = False
    lines = text.replace("\\\n", " ").splitlines()
    for line in lines:
        if line.startswith("```"):
            in_fence = not in_fence
            continue
        if in_fence or line.startswith("    ") or line.startswith("\t"):
            m = COMMAND.match(line.strip())
            if m:
                out.append(m[1].split(" #")[0].strip())
    for m in INLINE.finditer(" ".join(text.split())) if inline else ():
        out.append(m[1].strip())
    return out


def alternatives(args: str) -> list[list[str]]:
    """Each concrete argument list of a synopsis: ``a|b`` alternatives and ``[...]`` optional
    parts expanded; a one-letter placeholder (``--seed S``) becomes 1, the others (DIR, FILE)
stay: argparse takes them as paths."""
    opt = re.search(r"\[([^\[\]]*)\]", args)
    if opt:  # innermost optional part first: with and without it
        return alternatives(args[:opt.start()] + opt[1] + args[opt.end():]) + \
            alternatives(args[:opt.start()] + args[opt.end():])
    words = ["1" if re.fullmatch(r"[A-Z]", w) else w for w in shlex.split(args)]  # --seed S, --frame F: numbers
    choices = [w.split("|") if "|" in w and not w.startswith("-") else [w] for w in words]
    return [list(c) for c in itertools.product(*choices)]


def command_words(parser: argparse.ArgumentParser) -> set[str]:
    words = set()
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            for name, p in a.choices.items():
                words |= {name} | command_words(p)
    return words


def leaf(parser: argparse.ArgumentParser, argv: list[str]) -> argparse.ArgumentParser:
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction) and argv and argv[0] in a.choices:
            return leaf(a.choices[argv[0]], argv[1:])
    return parser


def documented(pages=PAGES) -> list[tuple[str, list[str]]]:
    words = command_words(build_parser())
    found = []
    for page in pages:
        # the other pages' inline spans are synopses and fragments (`--frame F`): their code blocks only
        for args in command_lines((ROOT / page).read_text(), inline=page in CONTRACT):
            for argv in alternatives(args):
                if set(argv) <= words | {"COMMAND", "--help"}:  # a command's name in prose, or `COMMAND --help`
                    continue
                found.append((page, argv))
    return found


def test_the_extraction():
    text = ("x `swarmgen verify` exits 1; `swarmgen plot graph DIR --threshold 25\n[--frame F]`\n"
            "    .venv/bin/swarmgen inspect data/nh16 [--json]      # a table\n"
            "```bash\nswarmgen export d --format airsim|png \\\n  --out o\n$ swarmgen render --out x\n```\n"
            "    pip install 'swarmgen[render]'   # swarmgen render / corrupt\n")
    assert command_lines(text) == ["inspect data/nh16 [--json]", "export d --format airsim|png    --out o",
                                   "render --out x", "verify", "plot graph DIR --threshold 25 [--frame F]"]
    assert alternatives("plot a|b d [--x [--y Y]]") == [
        ["plot", "a", "d", "--x", "--y", "1"], ["plot", "b", "d", "--x", "--y", "1"], ["plot", "a", "d"],
        ["plot", "b", "d"], ["plot", "a", "d", "--x"], ["plot", "b", "d", "--x"], ["plot", "a", "d"],
        ["plot", "b", "d"]]


def test_the_contract_pages_show_commands():
    pages = {page for page, _ in documented(CONTRACT)}
    assert pages == set(CONTRACT)
    assert len(documented(CONTRACT)) >= 30


@pytest.mark.parametrize("page, argv", documented(), ids=lambda x: " ".join(x) if isinstance(x, list) else x)
def test_a_documented_command_line_parses(page, argv, capsys):
    """Parses to a runnable command; on the contract pages with no hidden (older) spelling."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:
        raise AssertionError(f"{page}: `swarmgen {' '.join(argv)}` does not parse: {capsys.readouterr().err}") from e
    assert callable(args.func)
    if page in CONTRACT:
        hidden = [a for a in leaf(parser, argv)._actions if a.help == argparse.SUPPRESS]
        used = [a.option_strings[0] if a.option_strings else a.dest for a in hidden
                if any(s in argv for s in a.option_strings) or (not a.option_strings and getattr(args, a.dest, None))]
        assert not used, f"{page}: `swarmgen {' '.join(argv)}` uses the older spelling {used}; see docs/cli.md"


# --- every form the docs ever showed -----------------------------------------------------------
# (old form, current form): the old one calls the library exactly as the current one does.
# Collected from `git log -p` of README.md and docs/ (`grep swarmgen`).
SAME = [
    ("export data/quick --format airsim data/quick-airsim --no-progress",
     "export data/quick --format airsim --out data/quick-airsim --no-progress"),
    ("export data/nh16 --format png OUT", "export data/nh16 --format png --out OUT"),
    ("export DIR --format airsim OUT --image-paths names --first-index 1",
     "export DIR --format airsim --out OUT --image-paths names --first-index 1"),
    ("export DIR OUT --format airsim", "export DIR --format airsim --out OUT"),
    ("train --data data/nh16 --out runs/gat25 --fusion gat --threshold 25",
     "train data/nh16 --out runs/gat25 --fusion gat --threshold 25"),
    ("train --data data/nh16 --size 64x64 --epochs 4 --max-steps-per-epoch 60 --out r",
     "train data/nh16 --size 64x64 --epochs 4 --max-steps-per-epoch 60 --out r"),
    ("eval --checkpoint runs/gat25/best.pt --scenario all --visualize 4",
     "eval runs/gat25/best.pt --scenario all --visualize 4"),
    ("eval --checkpoint runs/g/best.pt --data d1 d2", "eval runs/g/best.pt d1 d2"),
    ("eval r/best.pt --scenario none --sweep drop=0,1 --sweep-dir DIR",
     "eval r/best.pt --scenario none --sweep drop=0,1 --out DIR"),
    ("reproduce table1 --data data/nh16 --out runs/table1", "reproduce table1 data/nh16 --out runs/table1"),
    ("corrupt data/nh16 --types mb,mb+sn --severities 1,3,5", "corrupt data/nh16 --types mb,mb+sn --intensities 1,3,5"),
    ("scene preview scenes/mixed.yaml --seed 0 --map-size 320 --out p",
     "scene preview --scene scenes/mixed.yaml --seed 0 --map-size 320 --out p"),
]
# (old form, what the one-line refusal must say): the word now means something else
REFUSED = [
    ("scene preview scenes/hilly.yaml --seed 0 --size 320 --view-size 240 --out p", "--map-size 320"),
    ("eval r/best.pt --json r/eval.json", "--out r/eval"),
    ("eval r/best.pt --out results.json", "give --out results"),
]
# where each command hands over to the library (monkeypatched to record its arguments)
ENTRY = {"export": ("swarmgen.tools.export", "export_dataset"), "train": ("swarmgen.train", "train"),
         "eval": ("swarmgen.train", "evaluate"), "reproduce": ("swarmgen.train", "reproduce_table1"),
         "corrupt": ("swarmgen.pipeline.corrupt", "corrupt_dataset"),
         "scene": ("swarmgen.tools.scene_preview", "scene_preview")}


class Called(Exception):
    pass


def _call(monkeypatch, tmp_path, argv: list[str]):
    import importlib

    module, name = ENTRY[argv[0]]

    def record(*args, **kwargs):
        raise Called(args, kwargs)

    monkeypatch.setattr(importlib.import_module(module), name, record)
    monkeypatch.chdir(tmp_path)  # relative paths: nothing lands in the checkout
    (tmp_path / "scenes").mkdir(exist_ok=True)
    (tmp_path / "scenes" / "mixed.yaml").write_text((ROOT / "scenes" / "mixed.yaml").read_text())
    with pytest.raises(Called) as e:
        main(argv)
    args, kwargs = e.value.args
    return args, {k: "<function>" if callable(v) else v for k, v in kwargs.items()}  # a log= lambda each call


@pytest.mark.parametrize("old, new", SAME)
def test_an_older_form_does_what_the_current_one_does(monkeypatch, tmp_path, old, new):
    assert _call(monkeypatch, tmp_path, shlex.split(old)) == _call(monkeypatch, tmp_path, shlex.split(new))


@pytest.mark.parametrize("old, words", REFUSED)
def test_an_older_form_whose_word_changed_is_refused_naming_the_new_one(capsys, tmp_path, monkeypatch, old, words):
    monkeypatch.chdir(tmp_path)
    rc = main(shlex.split(old))
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and words in err[0], err
    assert list(tmp_path.iterdir()) == []


def test_docs_cli_lists_every_older_spelling():
    """docs/cli.md's "Older spellings" section names each older form checked above."""
    section = OLDER.search((ROOT / "docs" / "cli.md").read_text())
    assert section, "docs/cli.md has no '## Older spellings' section"
    for words in ("export DIR OUT", "scene preview FILE", "--data", "--checkpoint", "--severities", "--sweep-dir",
                  "--json", "--size"):
        assert words in section[0], words
