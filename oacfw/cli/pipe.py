"""Standard output whose reader may go away (``oacfw ... | head``).

A command whose reader stopped reading ends as Unix tools end, quietly, with the shell's code
for it (:data:`BROKEN_PIPE`); a run or sweep goes on to the end first, writing its files,
with its output silenced: nothing it computes is lost because its printout was cut short.
Two guards: the console scripts wrap the main process's ``sys.stdout`` (:func:`guard_stdout`:
every writer, Hydra's log handlers too), and a job prints through :func:`emit`, in whatever
process runs it (a sweep's workers have stdouts of their own).
"""

from __future__ import annotations

import io
import os
import sys

#: exit code when the output's reader went away: 128 + SIGPIPE, as the shell reports a tool
#: that the signal ended (``yes | head``)
BROKEN_PIPE = 141
#: set when stdout's reader went away in this process
state = {"broken": False}


def silence_stdout() -> None:
    """Point stdout at ``/dev/null`` for the rest of the process (the interpreter flushes
    it again at exit: that flush is then quiet, not a second error) and remember why."""
    state["broken"] = True
    stream = getattr(sys.stdout, "_stream", sys.stdout)  # (under a GuardedStdout)
    try:
        fd = stream.fileno()
    except (AttributeError, OSError, ValueError, io.UnsupportedOperation):
        sys.stdout = open(os.devnull, "w")  # (a stream without a descriptor: replace it)
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, fd)
    os.close(devnull)


class GuardedStdout:
    """``sys.stdout`` whose reader may go away: the first write or flush that finds no
    reader silences stdout (:func:`silence_stdout`) instead of raising, whoever writes
    (the command, Hydra's log handlers, which hold ``sys.stdout`` as their stream)."""

    def __init__(self, stream):
        self._stream = stream

    def write(self, text: str) -> int:
        try:
            return self._stream.write(text)
        except BrokenPipeError:
            silence_stdout()
            return len(text)

    def flush(self) -> None:
        try:
            self._stream.flush()
        except BrokenPipeError:
            silence_stdout()

    def __getattr__(self, name: str):
        return getattr(self._stream, name)


def guard_stdout() -> None:
    """Replace ``sys.stdout`` with its :class:`GuardedStdout` (once)."""
    if not isinstance(sys.stdout, GuardedStdout):
        sys.stdout = GuardedStdout(sys.stdout)


def emit(*args, **kwargs) -> None:
    """``print(*args, **kwargs)`` to stdout, flushed; if its reader went away, stdout is
    silenced for the rest of the command (:func:`silence_stdout`) instead of raising."""
    try:
        print(*args, **kwargs, flush=True)
    except BrokenPipeError:
        silence_stdout()
