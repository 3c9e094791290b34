"""Argument types and the parser class shared by every ``swarmgen`` subcommand module."""

from __future__ import annotations

import argparse
import math


def int_at_least(low: int, what: str):
    """An argparse type: an integer >= ``low``, with a one-line message otherwise."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a {what}, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be a {what}, got {value}")
        return value
    return parse


positive_int = int_at_least(1, "positive integer")
seed_int = int_at_least(0, "non-negative integer")


def finite_float(low: float, inclusive: bool, what: str):
    """An argparse type: a finite number > ``low`` (>= when ``inclusive``)."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if not (math.isfinite(value) and (value >= low if inclusive else value > low)):
            raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}")
        return value
    return parse


positive_float = finite_float(0.0, False, "a positive number")
nonneg_float = finite_float(0.0, True, "a number >= 0")


class Parser(argparse.ArgumentParser):
    """Usage errors as one line (``swarmgen: error: ...``) and exit status 2.

    A command (a parser without subcommands) takes its positional arguments anywhere among
    the options: ``export DIR --format airsim OUT`` and ``train DIR --out RUN DIR2`` parse
    as they read (argparse's intermixed parsing; plain parsing would match every
    positional at the first one and refuse the later ones as unrecognized)."""

    _intermixing = False

    def parse_known_args(self, args=None, namespace=None):
        if self._intermixing or self._subparsers is not None:
            return super().parse_known_args(args, namespace)
        self._intermixing = True  # parse_known_intermixed_args calls parse_known_args itself
        try:
            return self.parse_known_intermixed_args(args, namespace)
        finally:
            self._intermixing = False

    def error(self, message: str):
        self.exit(2, f"swarmgen: error: {self.prog}: {message} (see {self.prog} --help)\n")


# what rendering imports (the `render` extra), checked before a command writes anything
RENDER_MODULES = ("mujoco", "OpenGL", "trimesh")
# what training and evaluation import (the `train` extra)
TRAIN_MODULES = ("torch", "torch_geometric", "torchvision")


def require(*modules: str) -> None:
    """Raise ModuleNotFoundError (``name`` = the module) for the first of ``modules`` that
    is not installed.  Commands call it before writing anything; ``swarmgen.cli.main``
    turns the error into one line naming the extra to install (``swarmgen[render]``)."""
    import importlib.util

    for module in modules:
        if importlib.util.find_spec(module) is None:
            raise ModuleNotFoundError(f"No module named {module!r}", name=module)
