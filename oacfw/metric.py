"""The Metric interface: scalars and time series computed from a run's trace."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, ClassVar, Literal

import numpy as np

from oacfw.params import PluginParams

if TYPE_CHECKING:
    from oacfw.run.trace import RunData

Direction = Literal["lower", "higher"]
Aggregation = Literal["mean", "max", "min", "sum"]


@dataclass(frozen=True)
class ScalarSpec:
    """Declaration of one scalar a metric produces.

    Attributes:
        name: key in ``RunResult.metrics`` (unique across metrics).
        unit: SI unit, e.g. ``"m"``, ``"rad/s^3"``, ``"1"`` for dimensionless, ``"steps"``.
        direction: whether ``"lower"`` or ``"higher"`` is better.
        aggregation: how values of several seeds combine in the leaderboard (mean +/- CI
            for ``"mean"``; the worst/best/total otherwise).
        description: one line for tables and docs.
    """

    name: str
    unit: str
    direction: Direction
    aggregation: Aggregation = "mean"
    description: str = ""


@dataclass
class MetricOutput:
    """What :meth:`Metric.compute` returns.

    Attributes:
        scalars: name -> value for the declared scalars (NaN when undefined for the run).
        series: name -> array over the trace's time axis (T,) or (T, k), for figures.
    """

    scalars: dict[str, float]
    series: dict[str, np.ndarray] = field(default_factory=dict)


class Metric(ABC):
    """A metric plugin.  Set ``name``, ``scalars`` (and optionally ``Params``), implement
    :meth:`compute`.  Metrics read only the trace, so old runs can be re-scored."""

    name: ClassVar[str]
    Params: ClassVar[type[PluginParams]] = PluginParams
    scalars: ClassVar[tuple[ScalarSpec, ...]] = ()

    def __init__(self, params: PluginParams | None = None):
        self.params = params if params is not None else self.Params()

    @abstractmethod
    def compute(self, run: RunData) -> MetricOutput:
        """Compute this metric for one run."""
