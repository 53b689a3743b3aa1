"""oacfw's reproducibility contract: what a re-run of a recorded run must give.

* **On one machine** (same CPU, same installed wheels, same environment) a run is
  bit-identical for a config and seed: every trace column but ``compute_us`` and every
  metric (``tests/test_runner.py`` and ``tests/test_reliability.py`` hold that).
* **Across machines or numerical paths** (another CPU, numpy's SIMD dispatch targets,
  OpenBLAS's kernel, thread counts) the last bits of floating-point results differ, and the
  1 kHz closed loop and the metrics' third differences (jerk) can amplify them.  No host key
  is trusted to mean "same bits": the CPU model string does not identify the kernels that
  numpy, OpenBLAS and the compiled libraries pick at run time.  Instead every re-run is
  compared with :func:`compare`: the run's outcome exactly (status, steps, scenario ID,
  config hash, success), each metric within the tolerance of its class
  (:data:`TOLERANCES`, chosen from the spread measured by ``tools/numerical_spread.py``
  and kept in ``docs/data/numerical-spread.json.gz``; ``docs/reproducibility.md`` shows
  both).
* **Numerically sensitive runs** are the exception: a run whose re-runs on the numerical
  paths of one machine already disagree beyond those tolerances (a chaotic closed loop:
  a contact, a controller switching between rows at a threshold, a motion that passes an
  obstacle on one side or the other by a hair) has metrics that are no
  reproducible quantity of the run.  ``compare(..., sensitive=True)`` holds its outcome
  exactly and only reports how far its metrics moved; they are held where they are
  reproducible, in the suite's headline over the seeds
  (:mod:`oacfw.reporting.headline_reproduce`).  The measurement names the digest's
  sensitive runs.

A metric's class follows from its unit and name (:func:`metric_class`), so a plugin's new
metric has a class without registering one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from oacfw.run.results import RunResult


@dataclass(frozen=True)
class Tolerance:
    """How far a re-run's metric may be from the recorded one.

    Two values agree when ``|a - b| <= abs_tol + rel_tol * max(|a|, |b|)``, or when both
    are below ``floor`` in magnitude (round-off by nature, e.g. a jerk of 1e-11 rad/s^3 of
    a robot that does not move), or both are ``None``/NaN (undefined).
    """

    abs_tol: float
    rel_tol: float
    floor: float = 0.0
    why: str = ""

    def agree(self, a: float | None, b: float | None) -> bool:  # noqa: D102
        undefined = [v is None or (isinstance(v, float) and math.isnan(v)) for v in (a, b)]
        if any(undefined):
            return all(undefined)
        if math.isinf(a) or math.isinf(b):
            return a == b
        if max(abs(a), abs(b)) <= self.floor:
            return True
        return abs(a - b) <= self.abs_tol + self.rel_tol * max(abs(a), abs(b))


#: metric class -> tolerance (docs/reproducibility.md: the measured spread behind each)
TOLERANCES: dict[str, Tolerance] = {
    "count": Tolerance(
        abs_tol=2.0, rel_tol=0.15,
        why="steps or events over a threshold: a value within round-off of the threshold "
            "flips a step, and a chattering controller's count moves with its chatter"),
    "length": Tolerance(
        abs_tol=1e-6, rel_tol=1e-3,
        why="distances, path lengths and tracking errors [m]: the closed loop carries "
            "round-off along the episode, most where contacts or chatter amplify it"),
    "kinematic": Tolerance(
        abs_tol=1e-9, rel_tol=5e-3, floor=1e-12,
        why="manipulabilities, projections, ratios and times: functions of q along the "
            "episode (fractions of steps over a threshold move by a step)"),
    "derivative": Tolerance(
        abs_tol=1e-3, rel_tol=0.25, floor=1e-6,
        why="jerks, accelerations and rates from finite differences of the trace: a "
            "difference of 1e-15 rad/s in one step is 1e-6 rad/s^3 after three differences "
            "at 1 ms, and the peaks of chattering controllers move with their chatter"),
}
#: the largest ratio of a tolerance to the spread measured for its class: a contract much
#: wider than what moved would hide a real change (tests/test_reproducibility.py)
MAX_MARGIN = 5.0

_COUNT_UNITS = {"steps", "events"}
_DERIVATIVE_UNITS = {"rad/s^3", "m/s^2", "rad/s^2", "m/s^3"}


def metric_class(name: str, unit: str) -> str:
    """The tolerance class of a metric scalar, from its unit and name."""
    if unit in _COUNT_UNITS:
        return "count"
    if unit in _DERIVATIVE_UNITS or name.startswith(("jerk_", "cmd_acc", "cmd_jerk")):
        return "derivative"
    if unit == "m":
        return "length"
    return "kinematic"


@dataclass
class Mismatch:
    """One quantity of a re-run outside the contract."""

    what: str
    recorded: Any
    again: Any
    rule: str

    def __str__(self) -> str:
        return f"{self.what}: recorded {self.recorded!r}, now {self.again!r} ({self.rule})"


@dataclass
class Comparison:
    """A re-run against its recorded result: ``ok`` when nothing is outside the contract.

    Attributes:
        run: which run (controller, scenario, seed).
        mismatches: what is outside the contract.
        sensitive: the run was compared as numerically sensitive (outcome only).
        moved: for a sensitive run, its metrics outside their per-run tolerance, which the
            contract does not hold per run.
    """

    run: str
    mismatches: list[Mismatch] = field(default_factory=list)
    sensitive: bool = False
    moved: list[Mismatch] = field(default_factory=list)

    @property
    def ok(self) -> bool:  # noqa: D102
        return not self.mismatches

    def __str__(self) -> str:
        if self.ok:
            if self.moved:
                return (f"{self.run}: within the reproducibility contract (numerically "
                        f"sensitive: outcome held; {len(self.moved)} metrics moved beyond "
                        "their per-run tolerance: "
                        f"{', '.join(m.what for m in self.moved)})")
            return f"{self.run}: within the reproducibility contract"
        return "\n  ".join([f"{self.run}: outside the reproducibility contract",
                            *map(str, self.mismatches)])


def success(metrics: dict[str, Any]) -> bool:
    """The headline's success of a run: no collision and no self-collision step."""
    return metrics.get("collision_steps") == 0 and metrics.get("self_collision_steps") == 0


def compare(recorded: RunResult, again: RunResult, *, sensitive: bool = False) -> Comparison:
    """Compare a re-run with its recorded result under the contract (see the module).

    ``sensitive``: the run is numerically sensitive (its re-runs on one machine's numerical
    paths disagree): its outcome is held exactly (but the step count of a run that stopped
    early: when its stop fired moves with its trajectory), its metrics only reported
    (:attr:`Comparison.moved`).
    """
    what = f"{recorded.controller.name} on {recorded.scenario_id or recorded.scenario.name} " \
           f"seed {recorded.seed}"
    out = Comparison(what, sensitive=sensitive)
    for key in ("status", "scenario_id", "n_steps", "config_hash"):
        a, b = getattr(recorded, key), getattr(again, key)
        if key == "n_steps" and sensitive and recorded.status != "completed":
            continue  # the step its stop fired at is a point of its chaotic trajectory
        if a != b:
            out.mismatches.append(Mismatch(key, a, b, "exact"))
    if set(recorded.metrics) != set(again.metrics):
        out.mismatches.append(Mismatch("metric names", sorted(recorded.metrics),
                                       sorted(again.metrics), "exact"))
        return out
    if success(recorded.metrics) != success(again.metrics):
        out.mismatches.append(Mismatch("success", success(recorded.metrics),
                                       success(again.metrics), "exact"))
    for name, a in recorded.metrics.items():
        info = recorded.metric_info.get(name)
        cls = metric_class(name, info.unit if info else "1")
        if not TOLERANCES[cls].agree(a, again.metrics[name]):
            tol = TOLERANCES[cls]
            (out.moved if sensitive else out.mismatches).append(Mismatch(
                name, a, again.metrics[name],
                f"{cls}: abs {tol.abs_tol:g} + rel {tol.rel_tol:g}, floor {tol.floor:g}"))
    return out


def rerun(recorded: RunResult, run_dir: Path) -> RunResult:
    """Run a recorded run again (same controller, scenario and plant with their validated
    parameters, seed and rate) into ``run_dir``."""
    from oacfw.run.runner import run

    spec = {kind: {"name": info.name, "params": info.params} for kind, info in
            (("controller", recorded.controller), ("scenario", recorded.scenario),
             ("plant", recorded.plant))}
    return run({**spec, "seed": recorded.seed, "control_rate_hz": recorded.control_rate_hz},
               run_dir)


def rerun_file(records: Path, out: Path) -> None:
    """Re-run every result of ``records`` (one ``result.json`` per line) in this process and
    write the new results, one per line, to ``out``: ``python -m oacfw.run.reproduce IN
    OUT`` does this in a fresh process, e.g. under another numerical path's environment."""
    import tempfile

    from oacfw.run.results import RunResult

    with tempfile.TemporaryDirectory() as tmp, out.open("w") as f:
        for i, line in enumerate(records.read_text().splitlines()):
            again = rerun(RunResult.model_validate_json(line), Path(tmp) / str(i))
            f.write(again.model_dump_json() + "\n")


if __name__ == "__main__":
    import sys

    if len(sys.argv) != 3:
        sys.exit("usage: python -m oacfw.run.reproduce RECORDS.jsonl OUT.jsonl")
    rerun_file(Path(sys.argv[1]), Path(sys.argv[2]))
