"""Start-up of the command-line tools, against the floor of the imports every command needs,
and a single run's wall time against its own episode.

Each round starts a fresh process, as a user does: the floor, ``python -c "import numpy,
pydantic"`` (the interpreter plus the two libraries oacfw's contracts are written in), the
command's module imported alone (:data:`MODULES`: oacfw's contracts, before any plugin),
and then the command (``oacfw --help``, ``oacfw-plugins list``), one after the other, so
that the three see the same moment of a shared machine whose speed drifts.  ``extra_info``
holds the medians [s] of each over the rounds, the command's ratio to the floor, and the
CPU (``lscpu``).

A single run (``oacfw +controller=flacco +scenario=drdo``, issue 24's goal: wall at most 1.25x
the episode's own time) is timed as a user starts it; ``extra_info`` holds the medians of
its wall time, of its ``phase_times`` (``result.json``: setup, episode, ground truth,
write, metrics), of what is outside :func:`oacfw.run.runner.run` (the interpreter, the
imports, Hydra's composition, the headline), what importing ``scipy.signal`` adds to the
floor (the metrics' largest part) and the ratio wall / episode.
Run with ``pytest benchmarks/test_bench_cli.py --benchmark-enable -s``; with
``OACFW_SPEED_DIR`` set, the medians go into docs/speed.md's start-up table
(``oacfw.reporting.speed_blocks.CLI_FILE``).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import cpu_model, record_speed

from oacfw.reporting.speed_blocks import CLI_FILE, LIBRARIES_KEY, RUN_LIBRARIES

BIN = Path(sys.executable).parent
ROUNDS = 9
FLOOR = [sys.executable, "-c", "import numpy, pydantic"]
COMMANDS = {
    "oacfw --help": [str(BIN / "oacfw"), "--help"],
    "oacfw-plugins list": [str(BIN / "oacfw-plugins"), "list"],
}
#: each command's module imported and nothing run: oacfw's contracts and what they import
#: (pydantic's models, pluggy, importlib.metadata), before any plugin module is loaded
MODULES = {"oacfw --help": "oacfw.cli.app", "oacfw-plugins list": "oacfw.cli.plugins"}


#: the commands' environment: bytecode written and reused, as a user's installation does
ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def _wall(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, timeout=120, env=ENV)
    return time.perf_counter() - t0


@pytest.mark.parametrize("what", list(COMMANDS))
def test_command_start_up(benchmark, what):
    cmd, module = COMMANDS[what], [sys.executable, "-c", f"import {MODULES[what]}"]
    for c in (FLOOR, module, cmd):  # bytecode written, files in the page cache, as on a
        _wall(c)  # second use
    laps = benchmark.pedantic(
        lambda: [(_wall(FLOOR), _wall(module), _wall(cmd)) for _ in range(ROUNDS)],
        rounds=1, iterations=1)
    floor, imported, median = (float(np.median(x)) for x in zip(*laps))
    info = dict(cpu=cpu_model(), median_s=median, floor_median_s=floor,
                module_median_s=imported, over_floor=median / floor)
    benchmark.extra_info.update(info)
    record_speed(CLI_FILE, what, median_s=median, floor_median_s=floor,
                 module=MODULES[what], module_median_s=imported)
    print(f"\n{what}: median {median:.2f} s over {ROUNDS} starts, {info['over_floor']:.1f}x "
          f"the floor started before it in each round ({floor:.2f} s); its module imported "
          f"alone {imported:.2f} s; {info['cpu']}")


SINGLE_RUN = ["+controller=flacco", "+scenario=drdo"]
RUN_ROUNDS = 3
#: the floor and scipy.signal (the jerk metrics' Savitzky-Golay filter), imported on top
SIGNAL = [sys.executable, "-c", "import numpy, pydantic, scipy.signal"]
#: the libraries every run imports, and nothing of oacfw
LIBRARIES = [sys.executable, "-c", "import " + ", ".join(RUN_LIBRARIES)]


def test_single_run_against_its_episode(benchmark, tmp_path):
    def one(k: int) -> dict[str, float]:
        out = tmp_path / f"r{k}"
        wall = _wall([str(BIN / "oacfw"), *SINGLE_RUN, f"hydra.run.dir={out}"])
        res = json.loads((out / "result.json").read_text())
        assert res["status"] == "completed"
        return dict(wall_s=wall, outside_run_s=wall - res["wall_time_s"], **res["phase_times"])

    one(-1)  # bytecode written, files in the page cache, as on a second use
    laps = benchmark.pedantic(lambda: [one(k) for k in range(RUN_ROUNDS)], rounds=1,
                              iterations=1)
    med = {key: float(np.median([lap[key] for lap in laps])) for key in laps[0]}
    # what importing scipy.signal adds to the floor (a part of the metrics' time)
    med["scipy_signal_import_s"] = float(np.median([-_wall(FLOOR) + _wall(SIGNAL)
                                                    for _ in range(ROUNDS)]))
    med[LIBRARIES_KEY] = float(np.median([_wall(LIBRARIES) for _ in range(ROUNDS)]))
    info = dict(cpu=cpu_model(), **{f"median_{k}": round(v, 3) for k, v in med.items()},
                wall_over_episode=round(med["wall_s"] / med["episode_s"], 2))
    benchmark.extra_info.update(info)
    record_speed(CLI_FILE, "single run", command=" ".join(SINGLE_RUN), **med)
    parts = ", ".join(f"{k} {v:.2f} s" for k, v in med.items() if k != "wall_s")
    print(f"\noacfw {' '.join(SINGLE_RUN)}: wall {med['wall_s']:.2f} s = "
          f"{info['wall_over_episode']:.2f}x its episode (medians of {RUN_ROUNDS}: {parts}); "
          f"{info['cpu']}")
