"""SIGTERM during an experiment as an exception, so that the way out runs.

Python's default for SIGTERM is to die at once: an experiment's spawned workers
(:func:`core.views.estimates.compute_estimates`) were left waiting on their pipes for good
(seen after a ``pkill``). Inside :func:`sigterm_unwinds` SIGTERM raises :class:`Terminated`
instead, and a process pool's ``with`` block stops its workers on the way out. ``pavlov
experiment`` (:mod:`server.cli`) and the experiment modules run as scripts
(:func:`run_main`) both use it.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence

__all__ = ["EXIT_TERMINATED", "Terminated", "run_main", "sigterm_unwinds"]

EXIT_TERMINATED = 143
"""Exit status after SIGTERM during an experiment (128 + SIGTERM)."""


class Terminated(BaseException):
    """SIGTERM arrived during an experiment (a ``BaseException``, as KeyboardInterrupt is,
    so that no ``except Exception`` swallows it on the way out)."""


@contextlib.contextmanager
def sigterm_unwinds() -> Iterator[None]:
    """SIGTERM raises :class:`Terminated` while inside (the handler before is put back on
    leaving). Only in the main thread, where signal handlers can be set; elsewhere it does
    nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def terminated(signum: int, frame: object) -> None:
        raise Terminated

    before = signal.signal(signal.SIGTERM, terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, before)


def run_main(main: Callable[[list[str]], int | None], argv: Sequence[str], prog: str) -> int:
    """An experiment module's ``__main__``: ``main(argv)`` inside :func:`sigterm_unwinds`;
    on SIGTERM one line, ``PROG: terminated``, and :data:`EXIT_TERMINATED`."""
    try:
        with sigterm_unwinds():
            return int(main(list(argv)) or 0)
    except Terminated:
        print(f"{prog}: terminated", file=sys.stderr)
        return EXIT_TERMINATED
