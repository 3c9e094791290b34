"""``swarmgen`` subcommands of the train subpackage (registered by cli/main.py)."""

from __future__ import annotations


def add_commands(sub) -> None:
    """Add this module's subcommands to the ``swarmgen`` subparsers ``sub``."""
