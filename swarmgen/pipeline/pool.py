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
    i, fn, args = job
    fn(*args, progress=_report)
    return i


def run_tasks(fn, tasks: list[tuple], workers: int, bar, env: dict | None = None, done=None) -> None:
    """Call ``fn(*args, progress=callback)`` for every ``args`` in ``tasks``.

    With ``workers > 1`` the calls run in that many fresh ("spawn") processes, which
    report progress (a count of views) through a queue into ``bar.update``; ``env``
    is exported in each worker before it runs anything.  ``fn`` must be a module-level
    function.  ``done(i)``, if given, is called in this process when task ``i`` has
    finished.
    """
    if workers <= 1 or len(tasks) <= 1:
        for i, args in enumerate(tasks):
            fn(*args, progress=bar.update)
            if done is not None:
                done(i)
        return
    ctx = mp.get_context("spawn")  # fresh processes: no inherited GL or thread state
    queue = ctx.Queue()
    with ctx.Pool(min(workers, len(tasks)), initializer=_init, initargs=(queue, env or {})) as pool:
        results = pool.imap_unordered(_call, [(i, fn, args) for i, args in enumerate(tasks)])
        pending = len(tasks)
        while pending:
            while not queue.empty():
                bar.update(queue.get())
            try:
                i = results.next(timeout=0.2)
                pending -= 1
            except mp.TimeoutError:
                continue
            if done is not None:
                while not queue.empty():  # this task's last views first
                    bar.update(queue.get())
                done(i)
        while not queue.empty():
            bar.update(queue.get())


def default_workers() -> int:
    """The default worker count of every job (``--workers``): the CPUs this process may
    run on (its affinity mask, which a container or ``taskset`` narrows;
    ``os.cpu_count()`` where there is none)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # no affinity masks on this platform
        return os.cpu_count() or 1
