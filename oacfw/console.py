"""The console scripts of ``[project.scripts]`` (and ``python -m oacfw``): each runs its
command's ``main`` and exits with the code it returns, through :func:`exit_with`.  The top
layer: it starts every command, and nothing imports it.

What they share: a reader that stops reading (``oacfw show RUN | head``) ends the command
quietly, as Unix tools end, with the shell's code for it (:data:`BROKEN_PIPE`), instead of
a ``BrokenPipeError`` traceback.  Each script imports its command's module only when it
runs, so that one command does not pay for another's imports.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from typing import NoReturn

#: exit code when the output's reader went away: 128 + SIGPIPE, as the shell reports a tool
#: that the signal ended (``yes | head``)
BROKEN_PIPE = 141


def exit_with(main: Callable[[], int | None]) -> NoReturn:
    """``sys.exit(main())``; if writing to stdout finds no reader any more, exit
    :data:`BROKEN_PIPE` without a traceback (what the command wrote to files stays)."""
    try:
        try:
            code = main()
        except SystemExit as exc:  # (argparse's --help and usage errors exit from inside)
            code = exc.code
        sys.stdout.flush()  # (a closed pipe shows up here at the latest)
    except BrokenPipeError:
        # the interpreter flushes stdout once more at exit: pointed at /dev/null, that
        # flush is quiet instead of a second "Exception ignored" message
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
        code = BROKEN_PIPE
    sys.exit(code)


def oacfw() -> NoReturn:
    """``oacfw`` and ``python -m oacfw``; Ctrl-C exits ``INTERRUPTED`` (130), saying so once
    (what the run computed is on disk, and its job has said where)."""
    from oacfw.cli.app import INTERRUPTED, main

    def run() -> int:
        try:
            return main()
        except KeyboardInterrupt as exc:
            if not getattr(exc, "reported", False):
                print("oacfw: interrupted (Ctrl-C)", file=sys.stderr)
            return INTERRUPTED

    exit_with(run)


def plugins() -> NoReturn:
    """``oacfw-plugins``."""
    from oacfw.cli.plugins import main

    exit_with(main)


def leaderboard() -> NoReturn:
    """``oacfw-leaderboard``."""
    from oacfw.reporting.publish import main

    exit_with(main)


def figures() -> NoReturn:
    """``oacfw-figures``."""
    from oacfw.reporting.figures import main

    exit_with(main)


def view() -> NoReturn:
    """``oacfw-view``."""
    from oacfw.reporting.replay import main

    exit_with(main)


def replay() -> NoReturn:
    """``oacfw-replay`` (the PyBullet plant's GUI replay)."""
    from oacfw_plugins.plants.pybullet_tools import replay_main

    exit_with(replay_main)


def animate() -> NoReturn:
    """``oacfw-animate`` (the PyBullet plant's rendered animation)."""
    from oacfw_plugins.plants.pybullet_tools import animate_main

    exit_with(animate_main)
