"""mkdocs hook: the CLI and configuration references are generated at build time from
the code (``swarmgen.cli.main.build_parser()`` and the config dataclasses), so they
never drift.  A page holding the line ``<!-- swarmgen:cli-reference -->`` or
``<!-- swarmgen:config-reference -->`` gets the generated text in its place.

The two generators are plain functions (tests/tools/test_docs_quickstart.py calls them).
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import json
import textwrap
import types
import typing

CLI_MARK = "<!-- swarmgen:cli-reference -->"
CONFIG_MARK = "<!-- swarmgen:config-reference -->"


def _cell(text: str) -> str:
    return " ".join(str(text).split()).replace("|", "\\|")


def _subcommands(parser: argparse.ArgumentParser):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help for a in action._choices_actions}
            for name, sub in action.choices.items():
                yield name, helps.get(name, ""), sub


def _argument_rows(parser: argparse.ArgumentParser) -> list[str]:
    rows = []
    for a in parser._actions:
        if isinstance(a, (argparse._HelpAction, argparse._SubParsersAction)) or a.help == argparse.SUPPRESS:
            continue  # hidden: older spellings (docs/cli.md lists them)
        if a.option_strings:
            name = ", ".join(f"`{o}`" for o in a.option_strings)
            if a.nargs != 0:
                name += f" `{a.metavar or a.dest.upper()}`"
        else:
            name = f"`{a.metavar or a.dest}`"
        extra = []
        if a.choices is not None and not isinstance(a.choices, dict):
            extra.append("one of " + ", ".join(f"`{c}`" for c in a.choices))
        if a.required and a.option_strings:
            extra.append("required")
        default = a.default
        if a.option_strings and a.nargs != 0 and default not in (None, argparse.SUPPRESS) and "default" not in (a.help or ""):
            extra.append(f"default `{default if not isinstance(default, list) else ','.join(map(str, default))}`")
        rows.append(f"| {name} | {_cell(a.help or '')}{' (' + '; '.join(extra) + ')' if extra else ''} |")
    return rows


def cli_reference(parser: argparse.ArgumentParser | None = None) -> str:
    """Markdown for every (sub)command of ``parser`` (default: the ``swarmgen`` parser)."""
    if parser is None:
        from swarmgen.cli.main import build_parser

        parser = build_parser()
    out: list[str] = []

    def walk(p: argparse.ArgumentParser, path: list[str], summary: str, depth: int):
        subs = list(_subcommands(p))
        if path:
            out.append(f"{'#' * min(depth + 1, 4)} `{' '.join(path)}`\n")
            desc = p.description or summary
            if desc:
                out.append(textwrap.fill(" ".join(desc.split()), 100) + "\n")
            out.append("```text\n" + p.format_usage().strip() + "\n```\n")
            rows = _argument_rows(p)
            if rows:
                out.extend(["| argument | meaning |", "|---|---|", *rows, ""])
        for name, help_, sub in subs:
            walk(sub, path + [name] if path else [p.prog, name], help_, depth + 1)

    walk(parser, [], "", 0)
    return "\n".join(out)


def _type_name(tp) -> str:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return " or ".join(_type_name(a) for a in args) + " or null"
    if origin in (list, tuple):
        args = [a for a in typing.get_args(tp) if a is not Ellipsis]
        if origin is tuple and len(set(args)) == 1 and len(args) > 1:
            return f"list of {len(args)} {_type_name(args[0])}"
        return f"list of {_type_name(args[0])}" if args else "list"
    if dataclasses.is_dataclass(tp):
        return f"mapping ({tp.__name__})"
    return getattr(tp, "__name__", str(tp))


def _default(f: dataclasses.Field):
    from swarmgen.config import to_dict

    if f.default is not dataclasses.MISSING:
        v = f.default
    elif f.default_factory is not dataclasses.MISSING:
        v = f.default_factory()
    else:
        return "required"
    if dataclasses.is_dataclass(v):
        return "see below"
    return "`" + json.dumps(to_dict(v)) + "`"


def _dataclass_section(cls, key_path: str, done: set, out: list[str]) -> None:
    if cls in done:
        return
    done.add(cls)
    hints = typing.get_type_hints(cls)
    out.append(f"### `{key_path}` ({cls.__name__})\n" if key_path else f"### top level ({cls.__name__})\n")
    doc = inspect.cleandoc(cls.__doc__ or "")
    if doc:
        out.append(doc + "\n")
    out.extend(["| key | type | default |", "|---|---|---|"])
    nested = []
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        tp = hints[f.name]
        if tp is typing.Any and dataclasses.is_dataclass(f.default_factory):
            tp = f.default_factory  # a field typed Any to parse shorthands itself (scene.traffic)
        out.append(f"| `{f.name}` | {_cell(_type_name(tp))} | {_cell(_default(f))} |")
        inner = [a for a in (typing.get_args(tp) or (tp,)) if dataclasses.is_dataclass(a)]
        nested.extend((a, f"{key_path}.{f.name}" if key_path else f.name) for a in inner)
    out.append("")
    for a, path in nested:
        _dataclass_section(a, path, done, out)


def config_reference() -> str:
    """Markdown tables of every key of the scene and trajectory YAML files (and the
    render options), generated from the config dataclasses, with the defaults as YAML."""
    import yaml

    from swarmgen.config import RenderConfig, SceneConfig, TrajectoryConfig, to_dict

    out: list[str] = []
    for title, cls, flag in (("Scene YAML (`--scene FILE`)", SceneConfig, "scenes/neighborhood.yaml"),
                             ("Trajectory YAML (`--trajectory FILE`)", TrajectoryConfig,
                              "trajectories/lissajous_grid.yaml"),
                             ("Render options (command-line flags of `swarmgen render`)", RenderConfig, None)):
        out.append(f"## {title}\n")
        if flag:
            out.append(f"Every key is optional; a missing key takes its default. `{flag}` spells out the "
                       "defaults. Unknown keys are errors that list the valid ones.\n")
        _dataclass_section(cls, "" if cls is not RenderConfig else "render", set(), out)
        if flag:
            out.append("Defaults as YAML:\n")
            out.append("```yaml\n" + yaml.safe_dump(to_dict(cls()), sort_keys=False, default_flow_style=None)
                       + "```\n")
    return "\n".join(out)


def on_page_markdown(markdown: str, page, config, files) -> str:  # mkdocs hook
    if CLI_MARK in markdown:
        markdown = markdown.replace(CLI_MARK, cli_reference())
    if CONFIG_MARK in markdown:
        markdown = markdown.replace(CONFIG_MARK, config_reference())
    return markdown
