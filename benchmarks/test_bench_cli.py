"""Start-up of the command-line tools, against the floor of the imports every command needs.

Each round starts a fresh process, as a user does: ``oacfw --help``, ``oacfw-plugins
list``, and the floor, ``python -c "import numpy, pydantic"`` (the interpreter plus the two
libraries oacfw's contracts are written in).  ``extra_info`` holds the median wall time
[s], its ratio to the floor's median measured in the same run, and the CPU (``lscpu``).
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
ROUNDS = 7
FLOOR: dict[str, float] = {}
COMMANDS = {
    "floor: import numpy, pydantic": [sys.executable, "-c", "import numpy, pydantic"],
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
    _wall(cmd)  # bytecode written, files in the page cache, as on a second use
    laps = benchmark.pedantic(lambda: [_wall(cmd) for _ in range(ROUNDS)], rounds=1,
                              iterations=1)
    median = float(np.median(laps))
    if what.startswith("floor"):
        FLOOR["s"] = median
    info = dict(cpu=cpu_model(), median_s=median,
                over_floor=median / FLOOR["s"] if FLOOR else None)
    benchmark.extra_info.update(info)
    print(f"\n{what}: median {median:.2f} s over {ROUNDS} starts"
          + (f", {info['over_floor']:.1f}x the floor" if FLOOR else "") + f"; {info['cpu']}")
