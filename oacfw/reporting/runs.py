"""Loading run directories: the one place that finds and reads ``result.json`` files.

Everything in :mod:`oacfw.reporting` (the leaderboard, its HTML page, the figures, the sweep
callback) reads runs through :func:`load_runs`; nothing in the core imports this package.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable, Sequence
import functools
from dataclasses import dataclass
from pathlib import Path

from oacfw.run.results import RunResult
from oacfw.run.rundir import read_claim

BASELINE = "baseline"
#: The paper's controllers in the paper's order (rows and colours follow it).
PAPER_CONTROLLERS = (BASELINE, "flacco", "ding", "escobedo")
#: Scenarios in the paper's order; others follow alphabetically.
SCENARIO_ORDER = ("srdo", "drdo")
#: Name of the folder of a sweep's reference runs (e.g. the paper's no-obstacle baseline of
#: Fig. 9a, written by the sweep callback): drawn and tabled, but never the reason the other
#: runs get a parameter label.
REFERENCE_DIR = "reference"


@dataclass
class Run:
    """One run found on disk."""

    path: Path
    result: RunResult

    @property
    def reference(self) -> bool:
        """A reference run: its directory is inside a :data:`REFERENCE_DIR` folder."""
        return self.path.parent.name == REFERENCE_DIR

    @functools.cached_property
    def values(self) -> dict[str, float | None]:
        v = dict(self.result.metrics)
        ct = self.result.compute_time
        if ct is not None:
            v["compute_p50_us"] = ct.p50_us
            v["compute_p99_us"] = ct.p99_us
            v["compute_p99_budget"] = ct.p99_us / ct.budget_us if ct.budget_us > 0 else None
            n = max(self.result.n_steps, 1)
            v["compute_over_budget"] = ct.over_budget_steps / n
        return v


def find_results(paths: Iterable[str | Path]) -> list[Path]:
    """Every ``result.json`` under the given directories (or the files themselves)."""
    found: set[Path] = set()
    for p in map(Path, paths):
        if p.is_file() and p.name == "result.json":
            found.add(p.resolve())
        elif p.is_dir():
            found.update(f.resolve() for f in p.rglob("result.json"))
        else:
            raise FileNotFoundError(f"no run directory or result.json at {p}")
    return sorted(found)


def load_runs(paths: Iterable[str | Path], use_index: bool = True
              ) -> tuple[list[Run], list[tuple[Path, str]]]:
    """Load every run under ``paths``, each run id once (the same run directory given
    twice, or copied, counts once; a copy whose result was edited is a different run).

    A directory is read through its results index (:mod:`oacfw.reporting.index`: one file
    instead of one per run, checked against every ``result.json``'s size, mtime and inode);
    ``use_index=False`` reads every file (hidden directories are skipped either way).

    Returns:
        ``(runs, bad)``: the runs, and what could not be counted, never dropped silently:
        each unreadable ``result.json`` with the reason, and each partial run directory
        (no ``result.json``: killed or still running).  Runs that repeat one experiment
        are all returned; a leaderboard counts them once (:func:`one_per_experiment`).
    """
    from oacfw.reporting.index import RunIndex

    paths = list(paths)
    found: dict[Path, RunResult] = {}
    bad: list[tuple[Path, str]] = []
    partial: set[Path] = set()
    for p in map(Path, paths):
        if p.is_file() and p.name == "result.json":
            try:
                found[p.resolve()] = RunResult.load(p)
            except Exception as exc:  # a corrupt file must not hide the others
                bad.append((p.resolve(), f"{type(exc).__name__}: {exc}"))
        elif p.is_dir():
            index = RunIndex(p, write=use_index)
            runs, unreadable = index.refresh(use_index)
            found.update(runs)
            bad.extend(unreadable)
            partial.update(index.partial)
        else:
            raise FileNotFoundError(f"no run directory or result.json at {p}")
    runs_out: list[Run] = []
    # run id -> the first result kept under it, and the JSON of every one kept (made only
    # once a run id repeats: serialising each of 10^4 results took ~1 s)
    first: dict[str, RunResult] = {}
    dumps: dict[str, set[str]] = {}
    for f in sorted(found):
        result = found[f]
        rid = result.run_id
        if rid is not None:  # a copy edited into another run is another run
            if rid not in first:
                first[rid] = result
            else:
                seen = dumps.setdefault(rid, {first[rid].model_dump_json()})
                dump = result.model_dump_json()
                if dump in seen:
                    continue
                seen.add(dump)
        runs_out.append(Run(f.parent, result))
    for d in sorted(partial):  # started, no result.json (oacfw.reporting.index._walk)
        holder = read_claim(d)
        why = ("still running" if holder is not None and holder.alive()
               else "killed or interrupted before its result was written")
        bad.append((d, f"partial run: no result.json ({why})"))
    return runs_out, bad


def one_per_experiment(runs: list[Run]) -> tuple[list[Run], list[tuple[Path, str]]]:
    """``runs`` without the repeats of an experiment already kept (the first by path), and
    one ``(path, why)`` per repeat left out.

    A run that repeats another's configuration (another run id, the same config hash) with
    the same numbers is the same experiment: a sweep repeated into another directory, or
    ``+controller=a,a``, on a deterministic plant would otherwise narrow every interval as
    if it were new evidence.  So are the seeds of a scenario without random variation
    (``seed=0,1,2`` on SRDO).  Repeats with other numbers, and every run on a robot (its
    trials are real repeats), all count.

    An experiment is a configuration (its hash) or, for a scenario that draws nothing from
    its seeded generator (``seed_used`` false: SRDO, DRDO), the configuration but the seed:
    every seed of it is the same scenario.  A run repeats a kept one of its experiment when
    :func:`oacfw.run.reproduce.compare` finds nothing outside the contract (but the config
    hash, which holds the seed)."""
    from oacfw.run.reproduce import compare

    groups: dict[str, list[Run]] = {}
    kept: list[Run] = []
    repeats: list[tuple[Path, str]] = []
    for r in runs:
        key = _experiment(r.result)
        same = groups.setdefault(key, []) if key is not None else []
        twin = next((k for k in same if k.result.run_id != r.result.run_id and all(
            m.what == "config_hash" for m in compare(k.result, r.result).mismatches)), None)
        if twin is None:
            same.append(r)
            kept.append(r)
            continue
        t = twin.result
        why = (f"the same configuration (config hash {t.config_hash})"
               if t.config_hash == r.result.config_hash else
               f"the same configuration but the seed ({r.result.seed} against {t.seed}), "
               f"and scenario {r.result.scenario_id or r.result.scenario.name} draws nothing "
               f"from its seed: every seed is the same scenario")
        repeats.append((r.path, f"repeats run {t.run_id} ({twin.path}): {why}, with the same "
                        "numbers (within the reproducibility contract): one experiment, "
                        "counted once"))
    return kept, repeats


def _experiment(result: RunResult) -> str | None:
    """What makes two runs one experiment (:func:`one_per_experiment`), or ``None``: the
    config hash, or the configuration but the seed (``seed_used`` false); and the versions,
    which make rows of their own (:func:`variant_keys`).  ``None`` (every run counts) for a
    plant that is not a simulation oacfw knows: a robot's (``exclusive_hardware``) trials
    are real repeats, however alike their numbers."""
    if not _simulated(result.plant.name):
        return None
    if result.seed_used is not False:
        return None if result.config_hash is None else json.dumps(
            [result.config_hash, *(_version(getattr(result, k)) for k in
                                   ("controller", "scenario", "plant"))])
    doc = {k: getattr(result, k).model_dump(mode="json") for k in ("controller", "scenario",
                                                                   "plant")}
    doc.update(scenario_id=result.scenario_id, rate=result.control_rate_hz,
               metrics=sorted(result.metrics))
    return "unseeded:" + json.dumps(doc, sort_keys=True)


def _fmt_param(v) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, (list, tuple, dict)):
        return json.dumps(v, separators=(",", ":"))
    return str(v)


_VERSION = re.compile(r"-v\d+$")


def scenario_label(result: RunResult) -> str:
    """A run's scenario as tables show it: the versioned ID (``drdo-v1``), or the bare
    name for a result written before scenarios had versions (never merged with either)."""
    return result.scenario_id or result.scenario.name


def unversioned(label: str) -> str:
    """``drdo-v1 [seed=..]`` -> ``drdo``: the plugin name of a scenario label."""
    return _VERSION.sub("", base_name(label))


def variant_keys(runs: Sequence[Run], kind: str, versioned: bool = True) -> dict[int, str]:
    """Display key of each run's ``kind`` plugin: its name, plus the parameters that differ.

    Runs of the same plugin with different parameters (a parameter sweep) must not be
    averaged together as if they were seeds: the parameters whose values differ among the
    runs of a plugin are appended, e.g. ``flacco [rho=0.3]``.  So is the plugin's version
    when runs of several versions of its distribution are read together, e.g. ``mylab_oac
    [version=0.2.0]``: a controller's next release is another row, never averaged with the
    one before.  An ``invalid`` run carries
    only the raw parameters it was given: it is counted in its plugin's row (the only one,
    or the one whose parameters agree with those it was given), never a row of its own
    unless its parameters fit no row or several.  :attr:`Run.reference` runs
    do not count when the others' labels are chosen; a reference run is labelled with the
    parameters in which it differs from them, e.g. ``drdo [obstacle_enabled=False]``
    beside plain ``drdo``.  Scenarios are keyed by
    their versioned ID (:func:`scenario_label`), so two versions of a scenario are never
    one column (``versioned=False``: by plugin name, as the paper's figures are drawn).

    Returns:
        ``id(run)`` -> key.
    """
    by_name: dict[str, list[Run]] = {}
    for r in runs:
        name = (scenario_label(r.result) if kind == "scenario" and versioned
                else display_name(getattr(r.result, kind)))
        by_name.setdefault(name, []).append(r)
    out: dict[int, str] = {}

    def differing(params: list[dict]) -> set[str]:
        """Parameters with more than one value among ``params``: over the distinct
        parameter sets (a sweep of 10^4 runs has a handful), linear in the runs."""
        distinct = list({json.dumps(p, sort_keys=True): p for p in params}.values())
        return {k for k in {k for p in distinct for k in p}
                if len({json.dumps(q.get(k), sort_keys=True) for q in distinct}) > 1}

    def label(name: str, p: dict, shown: Sequence[str]) -> str:
        var = ", ".join(f"{k}={_fmt_param(p.get(k))}" for k in shown)
        return f"{name} [{var}]" if var else name

    same = lambda a, b: json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)  # noqa: E731
    for name, rs in by_name.items():
        valid = [r for r in rs if r.result.status != "invalid"]
        main = [_versioned_params(getattr(r.result, kind)) for r in valid if not r.reference]
        keys = sorted(differing(main))
        variants: dict[str, dict] = {}  # the rows (columns) of the valid runs
        for r in valid:
            p = _versioned_params(getattr(r.result, kind))
            shown = keys
            if r.reference:
                shown = sorted(set(keys) | (differing([*main, p]) if main else set()))
            out[id(r)] = label(name, p, shown)
            if not r.reference:
                variants.setdefault(out[id(r)], p)
        for r in rs:
            if r.result.status != "invalid":
                continue
            # an invalid run joins its plugin's row: the one variant, or the one whose
            # parameters agree with those it was given; a row of its own only when none
            # or several do
            p = getattr(r.result, kind).params
            fits = [k for k, vp in variants.items()
                    if all(same(vp.get(x), p[x]) for x in keys if x in p)]
            out[id(r)] = (name if not variants else fits[0] if len(fits) == 1
                          else label(name, p, sorted(p)))
    return out


@functools.cache
def _simulated(plant: str) -> bool:
    """Whether ``plant`` is an installed plant that drives no hardware."""
    from oacfw.errors import ConfigError
    from oacfw.registry import default_registry

    try:
        return not default_registry().get("plant", plant).cls.exclusive_hardware
    except ConfigError:  # not installed here: nothing is known of it
        return False


def _version(info) -> str | None:
    """A plugin's distribution's version; a remote controller's: its client's (the WELCOME
    version in ``controller.provenance``)."""
    served = info.provenance.get("client_name") if info.provenance else None
    return info.provenance.get("client_version") if served else info.version


def _versioned_params(info) -> dict:
    """A plugin's parameters and its :func:`_version` under ``version`` (``plugin_version``
    if it has a parameter of that name)."""
    key = "plugin_version" if "version" in info.params else "version"
    return {**info.params, key: _version(info)}


def display_name(info) -> str:
    """A plugin's name on the board; a remote controller's names its client (the WELCOME
    name it recorded in ``controller.provenance``): ``remote:dls_damper_cpp``."""
    client = info.provenance.get("client_name") if info.provenance else None
    return f"{info.name}:{client}" if client else info.name


def base_name(key: str) -> str:
    return key.split(" [", 1)[0]


def row_order(name: str) -> tuple[int, str]:
    """Baseline first, then the paper's OACs in the paper's order, then by name."""
    base = base_name(name)
    return ((PAPER_CONTROLLERS.index(base), name) if base in PAPER_CONTROLLERS
            else (len(PAPER_CONTROLLERS), name))



def scenario_key(name: str) -> tuple[int, str]:
    """Sort key: the paper's scenarios first, in the paper's order (any version)."""
    plain = unversioned(name)
    return ((SCENARIO_ORDER.index(plain), name) if plain in SCENARIO_ORDER
            else (len(SCENARIO_ORDER), name))
