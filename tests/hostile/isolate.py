"""Run a read of a hostile file in a forked child process, so that a reader which
trusts the stored sizes and writes past its buffer (heap corruption, a segfault) fails
its test instead of ending the test session."""

from __future__ import annotations

import multiprocessing
import traceback

TIMEOUT = 60  # seconds a child may take (a tiny dataset loads in well under one)


def _run(fn, args, conn) -> None:
    try:
        fn(*args)
        conn.send((None, "", ""))
    except BaseException as e:  # everything crosses back as text: type name, message, traceback
        conn.send((type(e).__name__, str(e), traceback.format_exc()))


def in_child(fn, *args) -> tuple[str | None, str]:
    """``fn(*args)`` in a forked child: (the exception's type name or None, its message).
    A child that crashes or hangs fails the calling test with what happened."""
    ctx = multiprocessing.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)
    p = ctx.Process(target=_run, args=(fn, args, child))
    p.start()
    child.close()
    try:
        got = parent.recv() if parent.poll(TIMEOUT) else None
    except EOFError:  # the child died before sending
        got = None
    p.join(5)
    if p.is_alive():
        p.kill()
        p.join()
    if got is None:
        raise AssertionError(f"the read crashed or hung (child exit code {p.exitcode}): a reader that trusts the "
                             "stored sizes writes past its buffer")
    return got[0], got[1]
