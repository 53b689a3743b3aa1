"""The versioned result schema of one run (``result.json``)."""

from __future__ import annotations

import functools
import json
import math
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_serializer

from oacfw.errors import TraceError
from oacfw.run.files import write_text_atomic

SCHEMA_VERSION = 1
RunStatus = Literal["completed", "terminated", "failed", "invalid"]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid")


class PluginInfo(_Model):
    """One plugin used by a run.

    ``params`` are written to JSON with non-finite floats as the strings ``"inf"``,
    ``"-inf"`` and ``"nan"`` (JSON has no such numbers, and ``null`` would lose the value):
    a plugin's pydantic model reads them back, so a run can be re-run from its result.
    """

    kind: str
    name: str
    distribution: str | None = None
    version: str | None = None
    params: dict[str, Any] = Field(default_factory=dict, description="validated parameters")
    provenance: dict[str, Any] = Field(
        default_factory=dict, description="what the plugin reported about itself during the "
        "run (Controller.provenance), e.g. a remote controller's client name and version; "
        "left out of result.json when empty, so results of plugins that report nothing read "
        "and write as before it existed", exclude_if=lambda v: not v)

    @field_serializer("params", when_used="json")
    def _params_json(self, params: dict[str, Any]) -> dict[str, Any]:
        return _named_non_finite(params)


def _named_non_finite(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, dict):
        return {k: _named_non_finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_named_non_finite(v) for v in value]
    return value


class TimingStats(_Model):
    """Controller step wall time over a run [us]."""

    p50_us: float
    p99_us: float
    max_us: float
    mean_us: float
    budget_us: float = Field(description="control period [us]")
    over_budget_steps: int = Field(description="steps whose compute time exceeded the period")


class ErrorInfo(_Model):
    """Why a run failed."""

    type: str
    message: str
    phase: Literal["config", "setup", "episode", "ground_truth", "metrics", "write"]
    step: int | None = None
    traceback: str | None = None


class MetricInfo(_Model):
    """Declaration of a scalar metric, stored with the values so tables need no plugins."""

    metric: str = Field(description="the metric plugin that produced it")
    unit: str
    direction: Literal["lower", "higher"]
    aggregation: Literal["mean", "max", "min", "sum"]
    description: str = ""


class HostInfo(_Model):
    """The machine and numerical stack a run ran on.

    Timings compare only between runs of one CPU model, and results are bit-identical per
    seed on one machine but may differ in the last bits between CPUs (BLAS kernels and
    SIMD paths round differently), so both are recorded.
    """

    cpu: str = Field(description="CPU model name (/proc/cpuinfo), 'unknown' if unreadable")
    python: str
    packages: dict[str, str] = Field(default_factory=dict,
                                     description="versions of the numerical libraries")

    @classmethod
    def current(cls) -> HostInfo:
        """This process's host (read once, then cached)."""
        return _host()


@functools.cache
def _host() -> HostInfo:
    import platform
    from importlib import metadata

    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        cpu = platform.processor() or "unknown"
    packages = {}
    for dist in ("numpy", "scipy", "pin", "coal", "piqp"):
        try:
            packages[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            pass
    return HostInfo(cpu=cpu, python=platform.python_version(), packages=packages)


class PhaseTimes(_Model):
    """Wall time of each phase of :func:`oacfw.run.runner.run` [s]; they sum to ``wall_time_s``
    up to the bookkeeping between them.  Everything but ``episode_s`` is overhead of the
    benchmark, not of the controller."""

    setup_s: float = Field(0.0, description="plugins built, scenario drawn, plant reset")
    episode_s: float = Field(0.0, description="the control loop")
    ground_truth_s: float = Field(0.0, description="EE pose and clearances of every step")
    write_s: float = Field(0.0, description="trace.npz encoded, and the wait for its file "
                           "after the metrics (it is written while they are computed)")
    metrics_s: float = Field(0.0, description="every metric computed")


class RunResult(_Model):
    """Everything known about one run; written as ``result.json`` in its run directory.

    Attributes:
        schema_version: bumped on incompatible changes; :meth:`load` migrates old files.
        status: ``completed`` (ran its full duration), ``terminated`` (the plant ended it,
            e.g. on self-collision; see ``termination``), ``failed`` (an exception; see
            ``error``), ``invalid`` (bad configuration, nothing ran).
        metrics: scalar name -> value (``None`` when undefined, e.g. NaN).
        run_id: unique id of the run (a UUID's 32 hex digits); the leaderboard counts a
            run id once however often its directory is given.
        config_hash: :func:`oacfw.run.runner.config_hash` of the validated configuration; a
            resumed sweep skips a run whose complete result has the same hash.
    """

    schema_version: Literal[1] = SCHEMA_VERSION
    run_id: str | None = None
    config_hash: str | None = None
    oacfw_version: str
    created_at: str
    host: HostInfo | None = Field(None, description="the machine (None: written before "
                                  "hosts were recorded)")
    controller: PluginInfo
    scenario: PluginInfo
    scenario_id: str | None = Field(
        None, description="versioned scenario ID, e.g. 'drdo-v1' (None: written before "
        "scenarios had versions, or nothing ran)")
    plant: PluginInfo
    seed: int
    seed_used: bool | None = Field(
        None, description="whether the scenario drew from the generator its seed starts: "
        "false, every seed gives the same scenario (SRDO, DRDO) and runs that differ only in "
        "the seed repeat one experiment (None: nothing ran, or written before this was "
        "recorded)")
    control_rate_hz: float
    status: RunStatus
    termination: str | None = None
    end_time_s: float | None = Field(None, description="simulated time reached [s]")
    error: ErrorInfo | None = None
    n_steps: int = 0
    wall_time_s: float = 0.0
    phase_times: PhaseTimes | None = Field(
        None, description="where wall_time_s went (None: written before phases were timed)")
    compute_time: TimingStats | None = None
    cycle_time: TimingStats | None = Field(
        None, description="wall time of each control step spent in oacfw (controller, "
        "plant bookkeeping and command filter, recording), without the plant's wait on a "
        "robot's or simulator's clock")
    qp_fallbacks: int = Field(0, description="steps whose solve failed and used the fallback")
    metrics: dict[str, float | None] = Field(default_factory=dict)
    metric_info: dict[str, MetricInfo] = Field(default_factory=dict)
    metric_errors: dict[str, str] = Field(default_factory=dict)
    trace_file: str | None = "trace.npz"
    hidden_obstacle_steps: int = Field(
        0, description="steps at which an obstacle was hidden from the controller because "
        "the scenario gave it non-finite data (the contract of oacfw.types)")
    warnings: list[str] = Field(default_factory=list,
                                description="what the user should know (time budget, memory)")

    @property
    def complete(self) -> bool:
        """Whether the run ran to its end (``completed`` or ``terminated`` by the plant)."""
        return self.status in ("completed", "terminated")

    def save(self, path: str | Path) -> None:
        """Write ``result.json`` atomically (a reader never sees half of it)."""
        write_text_atomic(path, self.model_dump_json(indent=2) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> RunResult:
        """Read a ``result.json`` of this or an older schema version."""
        path = Path(path)
        try:
            raw = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise TraceError(f"cannot read result {path}: {exc}") from exc
        if not isinstance(raw, dict):
            raise TraceError(f"{path}: not a result (a JSON {type(raw).__name__}, expected an "
                             f"object)")
        version = raw.get("schema_version")
        if version != SCHEMA_VERSION:  # future: migrations keyed by version go here
            raise TraceError(f"{path}: schema_version {version!r} is not readable by this "
                             f"oacfw (reads {SCHEMA_VERSION})")
        try:
            return cls.model_validate(raw)
        except ValidationError as exc:
            first = exc.errors()[0]
            where = ".".join(map(str, first.get("loc", ()))) or "(top level)"
            raise TraceError(f"{path}: not a valid result: {exc.error_count()} problem(s), "
                             f"first at {where}: {first.get('msg')}") from None
