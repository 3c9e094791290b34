"""Argument types and the parser class shared by every ``swarmgen`` subcommand module."""

from __future__ import annotations

import argparse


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


class Parser(argparse.ArgumentParser):
    """Usage errors as one line (``swarmgen: error: ...``) and exit status 2."""

    def error(self, message: str):
        self.exit(2, f"swarmgen: error: {self.prog}: {message} (see {self.prog} --help)\n")
