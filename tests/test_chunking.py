"""Chunks of sweep jobs (oacfw.chunking): sized from warm jobs' times, guided to one job at
the end, every job exactly once and in order; bad chunk_s named."""

from __future__ import annotations

import math

import pytest

from oacfw.chunking import WINDOW, ChunkPlanner, check_chunk_s
from oacfw.errors import ParameterError


def test_chunks_are_single_jobs_until_a_warm_job_is_timed():
    planner = ChunkPlanner(20, workers=2, target_s=0.5)
    chunks = planner.chunks()
    assert [len(next(chunks)) for _ in range(3)] == [1, 1, 1]
    planner.record(3.0, cold=True)  # a worker's first job: its imports, not the job
    planner.record(3.1, cold=True)
    assert len(next(chunks)) == 1 and planner.job_s() is None
    planner.record(0.1, cold=False)
    assert planner.job_s() == 0.1 and len(next(chunks)) == 4  # 16 left: ceil(16/4) = 4


def test_a_chunk_takes_about_chunk_s_of_the_median_warm_job():
    planner = ChunkPlanner(10_000, workers=2, target_s=0.5)
    for t in (0.1, 0.12, 5.0):  # one slow outlier does not move the median
        planner.record(t, cold=False)
    assert planner.job_s() == 0.12
    assert planner.size(remaining=10_000) == 4  # int(0.5 / 0.12)
    planner.record(0.9, cold=False)
    planner.record(0.9, cold=False)
    assert planner.size(remaining=10_000) == 1  # jobs longer than chunk_s: one per task


def test_the_size_follows_the_last_warm_jobs_when_the_sweep_changes_kind():
    planner = ChunkPlanner(10_000, workers=2, target_s=1.0)
    for _ in range(WINDOW):
        planner.record(0.05, cold=False)
    assert planner.size(10_000) == 20
    for _ in range(WINDOW // 2 + 1):  # now 2 s runs
        planner.record(2.0, cold=False)
    assert planner.size(10_000) == 1


def test_chunks_shrink_to_one_job_as_the_sweep_ends_and_cover_every_job_once():
    planner = ChunkPlanner(40, workers=2, target_s=100.0)  # only the guided bound binds
    planner.record(0.1, cold=False)
    chunks = list(planner.chunks())
    sizes = [len(c) for c in chunks]
    assert sizes == [10, 8, 6, 4, 3, 3, 2, 1, 1, 1, 1]
    assert [i for c in chunks for i in c] == list(range(40))
    for c, before in zip(chunks, [40 - c.start for c in chunks]):
        assert len(c) == math.ceil(before / 4)


@pytest.mark.parametrize("n, workers", [(1, 2), (7, 3), (100, 1), (1000, 8)])
def test_every_job_is_in_exactly_one_chunk(n, workers):
    planner = ChunkPlanner(n, workers, target_s=0.5)
    seen = []
    for k, chunk in enumerate(planner.chunks()):
        seen += list(chunk)
        planner.record(0.01 * (1 + k % 3), cold=k < workers)
    assert seen == list(range(n))


def test_no_jobs_no_chunks():
    assert list(ChunkPlanner(0, workers=2, target_s=0.5).chunks()) == []


def test_chunk_s_zero_means_one_job_per_task():
    planner = ChunkPlanner(50, workers=2, target_s=0.0)
    planner.record(0.001, cold=False)
    assert {len(c) for c in planner.chunks()} == {1}


@pytest.mark.parametrize("bad", [-0.1, float("nan"), float("inf"), "fast", None, True])
def test_a_bad_chunk_s_is_named_with_what_is_allowed(bad):
    with pytest.raises(ParameterError) as err:
        check_chunk_s(bad)
    assert "hydra.launcher.chunk_s" in str(err.value) and ">= 0" in str(err.value)
    assert repr(bad) in str(err.value)


def test_a_good_chunk_s_is_a_float():
    assert check_chunk_s(0) == 0.0 and check_chunk_s(0.5) == 0.5
