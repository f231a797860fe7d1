"""Stopping a running command cleanly: SIGINT (Ctrl-C), SIGTERM (``kill``) and SIGHUP.

While a command runs inside :func:`unwind`, SIGINT raises ``KeyboardInterrupt`` and SIGTERM and
SIGHUP raise :class:`Terminated` in the main thread, so every ``with`` block unwinds as for an
error: output locks are released, partial outputs removed, a light field's ``OUT.partial`` kept
for the same command to resume. The CLI reports the stop in one line and exits with 128 + the
signal's number (130, 143, 129).

A library that runs Python callbacks (Mitsuba's render op, an import that fails with "an
exception set") can wrap or swallow the exception; :data:`stopped_by` records the signal all the
same, and code that falls back after a broad ``except`` calls :func:`raise_if_stopped` first.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

#: The signal that arrived while the current command ran, or None.
stopped_by: int | None = None

#: The signals :func:`unwind` turns into exceptions.
HANDLED = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class Terminated(BaseException):
    """Raised in the main thread when the process receives SIGTERM or SIGHUP (a
    ``BaseException``, like ``KeyboardInterrupt``, so that ``except Exception`` does not stop
    it); ``signum`` is the signal's number."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _stop(signum: int):
    return KeyboardInterrupt() if signum == signal.SIGINT else Terminated(signum)


def _on_signal(signum, frame):
    global stopped_by
    stopped_by = signum
    raise _stop(signum)


def raise_if_stopped() -> None:
    """Raise the signal's exception again when a signal arrived (for code that caught it in a
    broad ``except`` and would otherwise carry on)."""
    if stopped_by is not None:
        raise _stop(stopped_by)


@contextmanager
def unwind() -> Iterator[None]:
    """The signals of :data:`HANDLED` raise their exception inside the block (main thread only;
    elsewhere the block runs as it is); the previous handlers come back after it."""
    global stopped_by
    stopped_by = None
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    saved = {sig: signal.signal(sig, _on_signal) for sig in HANDLED}
    try:
        yield
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler)
