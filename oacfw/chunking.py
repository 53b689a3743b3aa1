"""Chunks of sweep jobs for joblib's workers: guided, sized by the jobs' measured times.

A worker that runs one job per task pays a round trip to the launching process for each
(~10 ms on a 2 GHz core: results pickled back, the next task sent, the launching process's
bookkeeping on the cores the workers share).  For runs of a tenth of a second that is a
tenth of the sweep.  Sending several jobs per task (a *chunk*) pays it once per chunk, but
a fixed chunk size is wrong for some sweep: too small for short runs, and for long runs it
makes the last workers wait for a whole chunk.

:class:`ChunkPlanner` sizes each chunk as it is sent:

- ``target_s / job_s`` jobs, where ``job_s`` is the median time of the last warm jobs
  (a worker's first job also imports the run's stack, so it is not counted) and
  ``target_s`` is ``hydra.launcher.chunk_s``: what one round trip is spread over;
- never more than ``ceil(remaining / (2 x workers))`` -- *guided self-scheduling*
  (Polychronopoulos & Kuck, 1987): chunks shrink as the sweep ends, to one job for the
  last ones, so the workers finish together within about one job;
- one job while no warm job has been timed yet.
"""

from __future__ import annotations

import math
import statistics
import threading
from collections import deque
from collections.abc import Iterator

from oacfw.errors import ParameterError

#: warm job times [s] the size is estimated from (the last ones: a sweep's jobs may change
#: kind as it goes, e.g. from short baseline runs to long Escobedo runs)
WINDOW = 32


def check_chunk_s(value: object) -> float:
    """``hydra.launcher.chunk_s`` as a float [s], or a :class:`ParameterError` naming it."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
            math.isfinite(value) and value >= 0):
        raise ParameterError("launcher oacfw_joblib", [(
            "hydra.launcher.chunk_s", value,
            "a time >= 0 [s] that one worker's chunk of jobs should take "
            "(0: one job per task)")])
    return float(value)


class ChunkPlanner:
    """Splits ``n_jobs`` jobs (positions ``0 .. n_jobs - 1``) into chunks for ``workers``
    workers, each sized when it is sent (see the module docstring).

    :meth:`chunks` is consumed by joblib (from its dispatching thread) while
    :meth:`record` is called with each finished job's time (from the thread collecting
    the results), so both hold a lock.
    """

    def __init__(self, n_jobs: int, workers: int, target_s: float) -> None:
        self.n_jobs, self.workers, self.target_s = n_jobs, max(1, workers), target_s
        self._warm: deque[float] = deque(maxlen=WINDOW)
        self._lock = threading.Lock()

    def record(self, duration_s: float, cold: bool) -> None:
        """A job took ``duration_s`` [s] in its worker; ``cold``: the worker's first job."""
        if not cold:
            with self._lock:
                self._warm.append(duration_s)

    def job_s(self) -> float | None:
        """The median time of the last :data:`WINDOW` warm jobs [s]; None before one."""
        with self._lock:
            return statistics.median(self._warm) if self._warm else None

    def size(self, remaining: int) -> int:
        """Jobs in the next chunk when ``remaining`` jobs are still to send (>= 1)."""
        guided = math.ceil(remaining / (2 * self.workers))
        job_s = self.job_s()
        if job_s is None or self.target_s <= 0:
            return 1
        by_time = int(self.target_s / job_s) if job_s > 0 else guided
        return max(1, min(by_time, guided))

    def chunks(self) -> Iterator[range]:
        """The chunks' job positions, in order, each sized when it is asked for."""
        start = 0
        while start < self.n_jobs:
            stop = start + self.size(self.n_jobs - start)
            yield range(start, stop)
            start = stop
