"""Findings, the report of a verify run, and named checks run in order."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class Problem:
    """One finding: the file (or dataset directory), the check that found it, what is
    wrong and how to fix it.  ``str`` gives the report's line:
    ``PATH: MESSAGE; FIX [check: NAME]``."""

    path: Path | str | None
    check: str
    message: str
    fix: str = ""

    def __str__(self) -> str:
        head = f"{self.path}: " if self.path is not None else ""
        fix = f"; {self.fix}" if self.fix else ""
        return f"{head}{self.message}{fix} [check: {self.check}]"


@dataclass
class Report:
    """Problems found (one :class:`Problem` each) and what was checked."""

    findings: list[Problem] = field(default_factory=list)
    files: int = 0
    bytes: int = 0

    @property
    def problems(self) -> list[str]:
        """The findings as the report's lines."""
        return [str(p) for p in self.findings]

    @property
    def checks_failed(self) -> set[str]:
        return {p.check for p in self.findings}

    @property
    def ok(self) -> bool:
        return not self.findings

    def text(self) -> str:
        if self.ok:
            return f"ok: {self.files} files, {self.bytes / 1e9:.2f} GB checked, no problems"
        return "\n".join(self.problems + [f"{len(self.findings)} problem(s) in {self.files} files checked"])


# what a check yields: a message (the file's fix is appended), (message, fix), or
# (check name, message, fix) for a check that runs named sub-checks (the frame checks)
Finding = str | tuple[str, str] | tuple[str, str, str]


@dataclass(frozen=True)
class Check:
    """A named check of one file.

    ``fn(ctx)`` yields its findings (nothing when the file passes).  ``gate``: the
    checks after it rely on what it checks, so a finding stops the file's checks there;
    ``needs``: names of earlier checks that must have passed for this one to run.
    """

    name: str
    fn: Callable[[Any], Iterable[Finding]]
    gate: bool = False
    needs: tuple[str, ...] = ()

    @property
    def doc(self) -> str:
        """The first line of the check function's docstring: what it checks."""
        return (self.fn.__doc__ or "").strip().splitlines()[0] if self.fn.__doc__ else ""


def _problem(path: Path, name: str, x: Finding, fix: str) -> Problem:
    if isinstance(x, str):
        return Problem(path, name, x, fix)
    return Problem(path, name, *x) if len(x) == 2 else Problem(path, *x)


def run_checks(checks: Iterable[Check], ctx, path: Path, fix: str) -> list[Problem]:
    """Run ``checks`` in order on one file's context; an ``OSError`` while a check reads
    (a damaged chunk) is that check's finding."""
    found: list[Problem] = []
    failed: set[str] = set()
    for c in checks:
        if any(n in failed for n in c.needs):
            continue
        try:
            mine = [_problem(path, c.name, x, fix) for x in c.fn(ctx)]
        except OSError as e:
            mine = [Problem(path, c.name, f"unreadable data ({e})", fix)]
        found += mine
        if mine:
            failed.add(c.name)
            if c.gate:
                break
    return found
