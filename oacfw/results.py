"""The versioned result schema of one run (``result.json``)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from oacfw.errors import TraceError

SCHEMA_VERSION = 1
RunStatus = Literal["completed", "terminated", "failed", "invalid"]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid")


class PluginInfo(_Model):
    """One plugin used by a run."""

    kind: str
    name: str
    distribution: str | None = None
    version: str | None = None
    params: dict[str, Any] = Field(default_factory=dict, description="validated parameters")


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


class RunResult(_Model):
    """Everything known about one run; written as ``result.json`` in its run directory.

    Attributes:
        schema_version: bumped on incompatible changes; :meth:`load` migrates old files.
        status: ``completed`` (ran its full duration), ``terminated`` (the plant ended it,
            e.g. on self-collision; see ``termination``), ``failed`` (an exception; see
            ``error``), ``invalid`` (bad configuration, nothing ran).
        metrics: scalar name -> value (``None`` when undefined, e.g. NaN).
    """

    schema_version: Literal[1] = SCHEMA_VERSION
    oacfw_version: str
    created_at: str
    controller: PluginInfo
    scenario: PluginInfo
    scenario_id: str | None = Field(
        None, description="versioned scenario ID, e.g. 'drdo-v1' (None: written before "
        "scenarios had versions, or nothing ran)")
    plant: PluginInfo
    seed: int
    control_rate_hz: float
    status: RunStatus
    termination: str | None = None
    end_time_s: float | None = Field(None, description="simulated time reached [s]")
    error: ErrorInfo | None = None
    n_steps: int = 0
    wall_time_s: float = 0.0
    compute_time: TimingStats | None = None
    qp_fallbacks: int = Field(0, description="steps whose solve failed and used the fallback")
    metrics: dict[str, float | None] = Field(default_factory=dict)
    metric_info: dict[str, MetricInfo] = Field(default_factory=dict)
    metric_errors: dict[str, str] = Field(default_factory=dict)
    trace_file: str | None = "trace.npz"

    def save(self, path: str | Path) -> None:
        Path(path).write_text(self.model_dump_json(indent=2) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> RunResult:
        """Read a ``result.json`` of this or an older schema version."""
        path = Path(path)
        try:
            raw = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise TraceError(f"cannot read result {path}: {exc}") from exc
        version = raw.get("schema_version")
        if version != SCHEMA_VERSION:  # future: migrations keyed by version go here
            raise TraceError(f"{path}: schema_version {version!r} is not readable by this "
                             f"oacfw (reads {SCHEMA_VERSION})")
        return cls.model_validate(raw)
