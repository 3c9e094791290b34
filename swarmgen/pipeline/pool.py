"""Running independent tasks in local worker processes with one progress bar."""

from __future__ import annotations

import multiprocessing as mp
import os
import signal

_QUEUE = None


def _init(queue, env: dict) -> None:
    global _QUEUE
    _QUEUE = queue
    os.environ.update(env)
    # Ctrl-C goes to the whole process group: let the parent alone handle it, so
    # workers do not print tracebacks (the parent's pool then stops them).
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _report(n: int) -> None:
    _QUEUE.put(n)


def _call(job):
    fn, args = job
    return fn(*args, progress=_report)


def run_tasks(fn, tasks: list[tuple], workers: int, bar, env: dict | None = None) -> None:
    """Call ``fn(*args, progress=callback)`` for every ``args`` in ``tasks``.

    With ``workers > 1`` the calls run in that many fresh ("spawn") processes, which
    report progress (a count of views) through a queue into ``bar.update``; ``env``
    is exported in each worker before it runs anything.  ``fn`` must be a module-level
    function.
    """
    if workers <= 1 or len(tasks) <= 1:
        for args in tasks:
            fn(*args, progress=bar.update)
        return
    ctx = mp.get_context("spawn")  # fresh processes: no inherited GL or thread state
    queue = ctx.Queue()
    with ctx.Pool(min(workers, len(tasks)), initializer=_init, initargs=(queue, env or {})) as pool:
        results = pool.imap_unordered(_call, [(fn, args) for args in tasks])
        pending = len(tasks)
        while pending:
            while not queue.empty():
                bar.update(queue.get())
            try:
                results.next(timeout=0.2)
                pending -= 1
            except mp.TimeoutError:
                pass
        while not queue.empty():
            bar.update(queue.get())
