"""Sweep speed (issue 11): parallel throughput, per-run overhead, the paper experiment, the
results index and the trace size.  Every figure is a ratio to a floor measured in the same
run; absolute numbers and the CPU model go into ``extra_info``.

    python -m pytest benchmarks/test_bench_sweeps.py --benchmark-enable -s
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import pytest

from oacfw.reporting.runs import load_runs

CPU = next((ln.split(":", 1)[1].strip() for ln in subprocess.run(
    ["lscpu"], capture_output=True, text=True).stdout.splitlines()
    if ln.startswith("Model name")), "unknown")


#: sweep directory -> the output (stdout and stderr) of the ``oacfw -m`` that ran it
OUTPUT: dict[Path, str] = {}


def sweep(out: Path, *args: str) -> float:
    """Run ``oacfw -m ARGS`` into ``out``; its wall time [s] (its output: :data:`OUTPUT`)."""
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "oacfw", "-m", *args,
                           f"hydra.sweep.dir={out}"], capture_output=True, text=True, env=env,
                          timeout=1800)
    wall = time.perf_counter() - t0
    assert proc.returncode == 0, proc.stderr[-3000:]
    OUTPUT[out] = proc.stdout + proc.stderr
    return wall


def launching_cpu_ms_per_job(out: Path) -> float:
    """CPU time [ms per job] the launching process of the joblib sweep ``out`` used while
    its workers ran the jobs (all its threads: dispatch, results, progress), from the
    launcher's ``Ran N jobs ... (X ms per job)`` log line: what it takes from the cores
    the workers share."""
    line = next(ln for ln in OUTPUT[out].splitlines() if "ms per job)" in ln)
    return float(line.rsplit("(", 1)[1].split()[0])


def results(out: Path) -> list[dict]:
    return [json.loads(f.read_text()) for f in sorted(out.glob("*/result.json"))]


def report(benchmark, **info) -> None:
    benchmark.extra_info.update(cpu=CPU, **info)
    print(f"\n[{CPU}] " + ", ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}"
                                   for k, v in info.items()))


def run_window(out: Path) -> float:
    """Wall time [s] from the first run's start to the last run's end in sweep ``out``:
    a run starts when it writes ``.hydra/config.yaml`` (just before ``run()``) and ends
    when it writes ``result.json``."""
    starts = [f.stat().st_mtime for f in out.glob("*/.hydra/config.yaml")]
    ends = [f.stat().st_mtime for f in out.glob("*/result.json")]
    return max(ends) - min(starts)


def steady_rate(out: Path, workers: int) -> float:
    """Runs per second of sweep ``out`` once every worker is warm: the runs that end after
    the last of the workers' first runs, over the time from that end to the last run's
    end.  A worker's first run imports the run's stack (Pinocchio, the plugins,
    ``scipy.signal``: ~1.6 s against ~0.1 s for a warm short run), so the first runs are
    the ``workers`` longest (by ``wall_time_s``); the first runs to start need not be, as
    one worker may start and finish a run before another has started.  What a long sweep
    sustains; the warm-up is in :func:`run_window`."""
    runs = [(json.loads(f.read_text())["wall_time_s"], f.stat().st_mtime)
            for f in out.glob("*/result.json")]  # (wall time, end)
    warm = max(end for _, end in sorted(runs)[-workers:])
    last = max(end for _, end in runs)
    return sum(end > warm for _, end in runs) / (last - warm)


_BURN = "s = 0\nfor i in range(12_000_000):\n    s += i\n"


def machine_parallel_speedup(repeats: int = 3) -> float:
    """The floor of a 2-vs-1-worker ratio: what this machine gives perfectly parallel
    CPU-bound work (two processes running a Python loop, one after the other vs at once;
    median of ``repeats``).  2.0 on two free cores; less on a VM whose vCPUs share their
    host with other loads."""
    def procs(n: int, together: bool) -> float:
        t0 = time.perf_counter()
        if together:
            ps = [subprocess.Popen([sys.executable, "-c", _BURN]) for _ in range(n)]
            for p in ps:
                p.wait()
        else:
            for _ in range(n):
                subprocess.run([sys.executable, "-c", _BURN], check=True)
        return time.perf_counter() - t0

    ratios = sorted(procs(2, False) / procs(2, True) for _ in range(repeats))
    return ratios[len(ratios) // 2]


#: 1-worker / 2-worker sweep pairs of the 40-run throughput benchmarks
PAIRS = 5


def paired_sweeps(tmp_path: Path, args: tuple[str, ...]) -> list[dict[str, float]]:
    """:data:`PAIRS` back-to-back pairs of the 40-run sweep ``args`` on 1 and 2 workers
    (in alternating order), into ``tmp_path/one<i>`` and ``two<i>``: per pair the wall
    times, run windows and steady rates, and their ratios (2 workers over 1)."""
    def measured(out: Path, workers: int) -> tuple[float, float, float]:
        """(wall, run window, steady rate) of one sweep on ``workers``."""
        wall = sweep(out, *args, f"hydra.launcher.n_jobs={workers}")
        assert len(results(out)) == 40
        return wall, run_window(out), steady_rate(out, workers)

    pairs = []
    for i in range(PAIRS):
        if i % 2 == 0:
            one, two = measured(tmp_path / f"one{i}", 1), measured(tmp_path / f"two{i}", 2)
        else:
            two, one = measured(tmp_path / f"two{i}", 2), measured(tmp_path / f"one{i}", 1)
        pairs.append({"end_to_end": one[0] / two[0], "run_window": one[1] / two[1],
                      "steady": two[2] / one[2],
                      "wall_1_worker_s": one[0], "wall_2_workers_s": two[0],
                      "window_1_worker_s": one[1], "window_2_workers_s": two[1],
                      "steady_runs_per_s_1_worker": one[2],
                      "steady_runs_per_s_2_workers": two[2]})
    return pairs


def pairs_report(tmp_path: Path, pairs: list[dict[str, float]],
                 floor: float) -> dict[str, object]:
    """The pairs' medians, each pair's ratios, the median run, the launching process's
    CPU per job and the ratios against the machine's ``floor``."""
    med = statistics.median
    m = {k: med(p[k] for p in pairs) for k in pairs[0]}
    runs = med(r["wall_time_s"] for r in results(tmp_path / "one0"))
    cpu_ms = med(launching_cpu_ms_per_job(tmp_path / f"two{i}") for i in range(PAIRS))
    return {**{f"{k}_median": v for k, v in m.items()},
            "speedup_steady_pairs": " ".join(f"{p['steady']:.2f}" for p in pairs),
            "speedup_run_window_pairs": " ".join(f"{p['run_window']:.2f}" for p in pairs),
            "speedup_end_to_end_pairs": " ".join(f"{p['end_to_end']:.2f}" for p in pairs),
            "median_run_wall_s": runs, "machine_parallel_speedup": floor,
            "launching_cpu_ms_per_job": cpu_ms, "launching_cpu_vs_run": cpu_ms / 1e3 / runs,
            "steady_vs_machine": m["steady"] / floor,
            "window_vs_machine": m["run_window"] / floor,
            "end_to_end_vs_machine": m["end_to_end"] / floor}


def test_40_short_runs_on_2_workers_vs_1(benchmark, tmp_path):
    """Throughput of 40 very short runs (baseline, SRDO, 0.5 s simulated: ~0.1 s each) on
    1 and 2 joblib workers: end to end (``oacfw -m`` from process start to its exit:
    start-up, worker start, the leaderboard at the end) and in the sweep's run window
    (first run start to last run end: what more workers speed up); both also as a
    fraction of what the machine gives perfectly parallel work
    (:func:`machine_parallel_speedup`), and once the workers are warm
    (:func:`steady_rate`: what a long sweep sustains).

    A VM's speed drifts by a third within minutes here, so the two sweeps are run as
    :data:`PAIRS` back-to-back pairs (:func:`paired_sweeps`) and each ratio is the median
    of the pairs' ratios.  Also on 2 workers: Hydra's own joblib launcher
    (``hydra/launcher=joblib``, which pickles the ~130 kB job context for every job) and
    joblib's fixed batches of 4 jobs per task, against the pairs' median 1-worker."""
    args = ("+controller=baseline", "+scenario=srdo", "seed=range(0,40)",
            "scenario.duration=0.5")
    pairs = benchmark.pedantic(paired_sweeps, args=(tmp_path, args), rounds=1, iterations=1)
    hydras = sweep(tmp_path / "hydras", *args, "hydra/launcher=joblib",
                   "hydra.launcher.n_jobs=2")
    batched = sweep(tmp_path / "batched", *args, "hydra.launcher.n_jobs=2",
                    "hydra.launcher.batch_size=4")
    info = pairs_report(tmp_path, pairs, machine_parallel_speedup())
    w1, one = info["window_1_worker_s_median"], info["wall_1_worker_s_median"]
    report(benchmark, **info,
           hydra_joblib_speedup_end_to_end=one / hydras,
           hydra_joblib_speedup_run_window=w1 / run_window(tmp_path / "hydras"),
           batch4_speedup_end_to_end=one / batched,
           batch4_speedup_run_window=w1 / run_window(tmp_path / "batched"),
           batch4_speedup_steady=steady_rate(tmp_path / "batched", 2) / info[
               "steady_runs_per_s_1_worker_median"], target=1.8)


def test_40_short_paper_scenario_runs_on_2_workers_vs_1(benchmark, tmp_path):
    """The same for 40 short runs of a paper scenario (Flacco on DRDO, its first 2 s:
    ~0.7 s each): where a sweep's fixed costs (the ``oacfw`` process's start-up, the
    workers' imports, the leaderboard) weigh less than in
    :func:`test_40_short_runs_on_2_workers_vs_1`."""
    args = ("+controller=flacco", "+scenario=drdo", "seed=range(0,40)",
            "scenario.duration=2.0")
    pairs = benchmark.pedantic(paired_sweeps, args=(tmp_path, args), rounds=1, iterations=1)
    report(benchmark, **pairs_report(tmp_path, pairs, machine_parallel_speedup()),
           target=1.8)


def overhead(out: Path, wall: float, workers: int = 1) -> dict[str, float]:
    """Per-run overhead of a sweep [s] and as a fraction of the mean episode: everything
    but the control loop (``phase_times.episode_s``) of the sweep's core-seconds
    (``wall x workers``), split into what ``run()`` spends outside the loop (set-up, ground
    truth, trace writing, metrics) and what is outside ``run()`` (process and worker
    start, composition, Hydra's job set-up, the leaderboard)."""
    rs = results(out)
    episode = sum(r["phase_times"]["episode_s"] for r in rs) / len(rs)
    in_run = sum(r["wall_time_s"] - r["phase_times"]["episode_s"] for r in rs) / len(rs)
    per_run = (wall * workers) / len(rs) - episode
    return {"episode_s": episode, "overhead_s": per_run, "in_run_s": in_run,
            "outside_run_s": per_run - in_run, "ratio": per_run / episode}


def steady_overhead(out: Path) -> dict[str, float]:
    """Per-run overhead of a warm one-worker sweep ``out``: for every run but the first
    (whose worker imports the run's stack), the time from the previous run's
    ``result.json`` to its own less its episode (``phase_times.episode_s``), i.e. its
    composition, Hydra's job set-up, ``.hydra/`` files, set-up, ground truth, trace writing
    and metrics.  Medians over those runs [s], and the median of overhead / episode: what a
    long sweep pays per run, without the sweep's fixed costs (process start, the first
    run's imports, the leaderboard), whose run-to-run noise the slope of
    :func:`test_per_run_overhead_outside_the_episode_of_10s_drdo` also carries."""
    rs = sorted(((f.stat().st_mtime, json.loads(f.read_text()))
                 for f in out.glob("*/result.json")), key=lambda x: x[0])  # in run order
    per, inside, ratio = [], [], []
    for (t_prev, _), (t, r) in zip(rs, rs[1:]):
        ep = r["phase_times"]["episode_s"]
        per.append(t - t_prev - ep)
        inside.append(r["wall_time_s"] - ep)
        ratio.append(per[-1] / ep)
    med = statistics.median
    return {"overhead_s": med(per), "in_run_s": med(inside),
            "outside_run_s": med(per) - med(inside), "ratio": med(ratio)}


def test_per_run_overhead_outside_the_episode_of_10s_drdo(benchmark, tmp_path):
    """Overhead per run of 10 s DRDO Flacco runs (:func:`overhead`): a lone run, sweeps of 4
    and 12 runs on 1 worker, 12 runs on 2 workers, and the marginal cost of one more run in
    a sweep (the slope from 4 to 12 runs on 1 worker: what a large sweep pays per run)."""
    base = ("+controller=flacco", "+scenario=drdo")
    lone = sweep(tmp_path / "lone", *base, "hydra.launcher.n_jobs=1")
    four = sweep(tmp_path / "four", *base, "seed=range(0,4)", "hydra.launcher.n_jobs=1")
    twelve = benchmark.pedantic(sweep, args=(tmp_path / "twelve", *base, "seed=range(0,12)",
                                             "hydra.launcher.n_jobs=1"), rounds=1, iterations=1)
    two = sweep(tmp_path / "two", *base, "seed=range(0,12)", "hydra.launcher.n_jobs=2")
    o = {name: overhead(tmp_path / name, wall, workers) for name, wall, workers in
         (("lone", lone, 1), ("four", four, 1), ("twelve", twelve, 1), ("two", two, 2))}
    ep = o["twelve"]["episode_s"]
    # the extra overhead of 8 more runs (episodes subtracted per sweep: the machine's speed
    # drifts between sweeps)
    marginal = (12 * o["twelve"]["overhead_s"] - 4 * o["four"]["overhead_s"]) / 8
    info = {f"{name}_{k}": v for name, d in o.items() for k, v in d.items()}
    steady = {f"steady_{k}": v for k, v in steady_overhead(tmp_path / "twelve").items()}
    report(benchmark, **info, marginal_overhead_s=marginal, marginal_ratio=marginal / ep,
           **steady, target=0.15)


def test_paper_experiment_end_to_end_vs_half_the_sum_of_its_episodes(benchmark, tmp_path):
    wall = benchmark.pedantic(sweep, args=(tmp_path / "paper", "+experiment=paper"),
                              rounds=1, iterations=1)
    rs = results(tmp_path / "paper")
    assert len(rs) == 8
    runs = sum(r["wall_time_s"] for r in rs)
    report(benchmark, wall_s=wall, sum_run_walls_s=runs,
           ratio_to_half_sum_of_runs=wall / (runs / 2))


@pytest.fixture(scope="module")
def ten_thousand_runs(tmp_path_factory):
    """10^4 run directories generated from the results of a real 4-run sweep."""
    import random

    src = tmp_path_factory.mktemp("seed") / "sweep"
    sweep(src, "+controller=baseline,flacco", "+scenario=srdo,drdo", "scenario.duration=0.3")
    base = results(src)
    root = tmp_path_factory.mktemp("big")
    rng = random.Random(0)
    for i in range(10_000):
        r = json.loads(json.dumps(base[i % len(base)]))
        r["seed"] = i // len(base)
        r["run_id"] = f"{i:032x}"  # each its own run, as in a real sweep
        r["metrics"] = {k: v * (1 + 0.01 * rng.random()) if isinstance(v, float) else v
                        for k, v in r["metrics"].items()}
        d = root / f"{i}_{r['controller']['name']}_{r['scenario']['name']}_s{r['seed']}"
        d.mkdir()
        (d / "result.json").write_text(json.dumps(r, indent=2))
    return root


def leaderboard(root: Path, out: Path) -> float:
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "oacfw.reporting.publish", str(root), "-o",
                           str(out)], capture_output=True, text=True, timeout=1800)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return time.perf_counter() - t0


def test_leaderboard_over_10k_run_directories(benchmark, ten_thousand_runs, tmp_path):
    t0 = time.perf_counter()
    direct, _ = load_runs([ten_thousand_runs], use_index=False)
    read_all = time.perf_counter() - t0
    cold = leaderboard(ten_thousand_runs, tmp_path / "cold")  # builds the index
    warm = benchmark.pedantic(leaderboard, args=(ten_thousand_runs, tmp_path / "warm"),
                              rounds=1, iterations=1)
    assert len(direct) == 10_000
    report(benchmark, runs=len(direct), load_every_file_s=read_all,
           leaderboard_first_s=cold, leaderboard_indexed_s=warm, target_s=10.0)


def test_trace_size_of_a_10s_drdo_run_per_layout(benchmark, tmp_path):
    from oacfw.runner import run

    sizes = {}
    for ctrl in ("baseline", "flacco", "ding", "escobedo"):
        for lay in ("compact", "light", "full"):
            d = tmp_path / f"{ctrl}_{lay}"
            run({"controller": {"name": ctrl}, "scenario": {"name": "drdo"},
                 "trace_storage": lay}, d)
            sizes[f"{ctrl}_{lay}_MB"] = (d / "trace.npz").stat().st_size / 1e6
    benchmark.pedantic(lambda: None, rounds=1, iterations=1)
    report(benchmark, **sizes, target_compact_MB=1.5)
