"""The console scripts of ``[project.scripts]`` (and ``python -m oacfw``): each runs its
command's ``main`` and exits with the code it returns, through :func:`exit_with`.  The top
layer: it starts every command, and nothing imports it.

What they share: a reader that stops reading (``oacfw show RUN | head``) ends the command
quietly, as Unix tools end, with the shell's code for it (:data:`BROKEN_PIPE`), instead of
a ``BrokenPipeError`` traceback (:mod:`oacfw.cli.pipe`).  Each script imports its command's module only when it
runs, so that one command does not pay for another's imports.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable
from typing import NoReturn

from oacfw.cli.pipe import BROKEN_PIPE, guard_stdout, silence_stdout, state


def exit_with(main: Callable[[], int | None]) -> NoReturn:
    """``sys.exit(main())``; if writing to stdout found no reader any more, exit
    :data:`BROKEN_PIPE` without a traceback, unless the command failed otherwise (its own
    code then: a failure outranks a cut printout).  What the command wrote to files stays."""
    code: int | str | None = 0
    state["broken"] = False
    guard_stdout()
    try:
        try:
            code = main()
        except SystemExit as exc:  # (argparse's --help and usage errors exit from inside)
            code = exc.code
        sys.stdout.flush()  # (a closed pipe shows up here at the latest)
    except BrokenPipeError:
        silence_stdout()
    sys.exit(code or (BROKEN_PIPE if state["broken"] else code))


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


def _command(target: str, script: str) -> Callable[[], NoReturn]:
    """The console script ``script`` that imports ``target`` (``module:function``, the
    command's ``main``) when it runs and exits with its code (:func:`exit_with`)."""
    module, _, name = target.partition(":")

    def start() -> NoReturn:
        exit_with(getattr(importlib.import_module(module), name))

    start.__doc__ = f"``{script}``: ``{target}``."
    return start


plugins = _command("oacfw.cli.plugins:main", "oacfw-plugins")
leaderboard = _command("oacfw.reporting.publish:main", "oacfw-leaderboard")
figures = _command("oacfw.reporting.figures:main", "oacfw-figures")
view = _command("oacfw.reporting.replay:main", "oacfw-view")
replay = _command("oacfw_plugins.plants.pybullet_tools:replay_main", "oacfw-replay")
animate = _command("oacfw_plugins.plants.pybullet_tools:animate_main", "oacfw-animate")
