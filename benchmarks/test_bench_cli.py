"""Start-up of the command-line tools, against the floor of the imports every command needs.

Each round starts a fresh process, as a user does: the floor, ``python -c "import numpy,
pydantic"`` (the interpreter plus the two libraries oacfw's contracts are written in), and
then the command (``oacfw --help``, ``oacfw-plugins list``), one after the other, so that
the two see the same moment of a shared machine whose speed drifts.  ``extra_info`` holds
the medians [s] of both over the rounds, their ratio, and the CPU (``lscpu``).
Run with ``pytest benchmarks/test_bench_cli.py --benchmark-enable -s``.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import cpu_model

BIN = Path(sys.executable).parent
ROUNDS = 9
FLOOR = [sys.executable, "-c", "import numpy, pydantic"]
COMMANDS = {
    "oacfw --help": [str(BIN / "oacfw"), "--help"],
    "oacfw-plugins list": [str(BIN / "oacfw-plugins"), "list"],
}


def _wall(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, timeout=120)
    return time.perf_counter() - t0


@pytest.mark.parametrize("what", list(COMMANDS))
def test_command_start_up(benchmark, what):
    cmd = COMMANDS[what]
    _wall(FLOOR), _wall(cmd)  # bytecode written, files in the page cache, as on a second use
    laps = benchmark.pedantic(lambda: [(_wall(FLOOR), _wall(cmd)) for _ in range(ROUNDS)],
                              rounds=1, iterations=1)
    floor, median = (float(np.median(x)) for x in zip(*laps))
    info = dict(cpu=cpu_model(), median_s=median, floor_median_s=floor,
                over_floor=median / floor)
    benchmark.extra_info.update(info)
    print(f"\n{what}: median {median:.2f} s over {ROUNDS} starts, {info['over_floor']:.1f}x "
          f"the floor started before it in each round ({floor:.2f} s); {info['cpu']}")
