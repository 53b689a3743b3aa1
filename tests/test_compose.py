"""Composition at sweep scale (oacfw/sweep/compose.py, hydra/sweeper=oacfw): the same configs as
Hydra's own composition, one early check per override shape, and the sweeper found however
oacfw is installed."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from hydra import compose, initialize_config_module
from hydra.core.global_hydra import GlobalHydra
from omegaconf import OmegaConf

from oacfw.cli.app import register_configs
from oacfw.sweep.compose import (SharedConfigRepository, SweepConfigLoader, representatives,
                           share_composition)
from oacfw.registry import default_registry

CASES = [
    ["+controller=baseline", "+scenario=srdo", "seed=3"],
    ["+controller=flacco", "+scenario=drdo", "plant=pybullet", "++controller.rho=0.3"],
    ["+controller=ding", "+scenario=crossing", "++scenario.duration=2", "trace_storage=light"],
    ["+experiment=paper"],
    ["+controller=escobedo", "+scenario=srdo", "hydra/launcher=basic", "hydra.job.chdir=false"],
    ["+controller=cbf", "+scenario=approach", "~overwrite", "hydra.sweep.subdir=x${seed}"],
]


@pytest.fixture(scope="module")
def composer():
    register_configs(default_registry())
    GlobalHydra.instance().clear()
    with initialize_config_module("oacfw.conf", version_base="1.3"):
        yield GlobalHydra.instance().config_loader()
    GlobalHydra.instance().clear()


def composed(overrides):
    cfg = compose("config", overrides=overrides, return_hydra_config=True)
    return OmegaConf.to_container(cfg, resolve=False)


def test_the_shared_repository_composes_exactly_what_hydra_composes(composer):
    stock = [composed(c) for c in CASES]
    original = composer.repository
    share_composition(composer)
    try:
        assert isinstance(composer.repository, SharedConfigRepository)
        shared = [composed(c) for c in CASES]
        again = [composed(c) for c in CASES]  # from the cache, which hands out copies
    finally:
        composer.repository = original
    for case, a, b, c in zip(CASES, stock, shared, again):
        assert a == b == c, case


def test_a_cached_config_cannot_be_changed_through_what_it_handed_out(composer):
    original = composer.repository
    share_composition(composer)
    try:
        repo = composer.repository
        first = repo.load_config("config")
        first.config.seed = 12345
        assert repo.load_config("config").config.seed == 0
    finally:
        composer.repository = original


# jobs of one sweep, in the order a launcher composes them: each family's later jobs come
# from the first one's composition (SweepConfigLoader) unless their shape differs
JOBS = [
    [["+controller=flacco", "+scenario=drdo", f"seed={s}"] for s in (0, 7, 12)],
    [["+controller=ding", "+scenario=crossing", f"++scenario.duration={d}", "trace_storage=light",
      f"overwrite={b}"] for d, b in ((2, "true"), (0.25, "false"), ("1e-1", "null"))],
    [["+experiment=paper", f"seed={s}", f"+extra={v}"] for s, v in ((1, "a"), (2, "'b c'"),
                                                                     (3, "${seed}"))],
    [["+controller=cbf", "+scenario=approach", "~overwrite", f"seed={s}",
      "hydra.job.chdir=false"] for s in (4, 5)],
    [["+controller=baseline", "+scenario=srdo", f"++controller.params={v}"]
     for v in ("{a:1}", "{b:2}")],  # dict values: composed in full
    [["+controller=escobedo", "+scenario=srdo", f"metrics={v}"] for v in ("[jerk]", "null")],
]


def test_a_sweeps_later_jobs_compose_exactly_what_hydra_composes(composer, monkeypatch):
    import oacfw.sweep.compose as compose_mod
    from hydra._internal.config_loader_impl import ConfigLoaderImpl
    from hydra.types import RunMode

    monkeypatch.setattr(compose_mod, "_TEMPLATES", {})
    monkeypatch.setenv("OACFW_TEST_ENV", "copied")
    master = composer.load_configuration(
        "config", ["hydra.sweep.dir=/tmp/oacfw-compose-test", "hydra.job.env_copy=[OACFW_TEST_ENV]"],
        RunMode.MULTIRUN)
    original = composer.__class__
    for family in JOBS:
        stock = [ConfigLoaderImpl.load_sweep_config(composer, master, job) for job in family]
        composer.__class__ = SweepConfigLoader
        try:
            ours = [composer.load_sweep_config(master, job) for job in family]
        finally:
            composer.__class__ = original
        for job, a, b in zip(family, stock, ours):
            assert (OmegaConf.to_container(a, resolve=False)
                    == OmegaConf.to_container(b, resolve=False)), job
            run_keys = [k for k in a if k != "hydra"]  # hydra.* needs the job's number
            assert (OmegaConf.to_yaml(OmegaConf.masked_copy(a, run_keys), resolve=True)
                    == OmegaConf.to_yaml(OmegaConf.masked_copy(b, run_keys), resolve=True)), job
            assert OmegaConf.is_struct(b) and not OmegaConf.is_readonly(b.hydra), job
            assert b.hydra.job.env_set.OACFW_TEST_ENV == "copied"
    # one composition per family of scalar values, one per job with a list or dict value
    assert len(compose_mod._TEMPLATES) == 4 + 2 + 2


def test_a_later_job_with_a_bad_hydra_value_or_an_added_key_composes_as_hydra_does(
        composer, monkeypatch):
    import oacfw.sweep.compose as compose_mod
    from hydra.errors import ConfigCompositionException
    from hydra.types import RunMode

    monkeypatch.setattr(compose_mod, "_TEMPLATES", {})
    master = composer.load_configuration("config", [], RunMode.MULTIRUN)
    original = composer.__class__
    composer.__class__ = SweepConfigLoader
    try:
        composer.load_sweep_config(master, ["+controller=flacco", "+scenario=drdo",
                                            "hydra.job.chdir=false"])
        with pytest.raises(ConfigCompositionException, match="hydra.job.chdir=maybe"):
            composer.load_sweep_config(master, ["+controller=flacco", "+scenario=drdo",
                                                "hydra.job.chdir=maybe"])
        composer.load_sweep_config(master, ["+controller=flacco", "+scenario=drdo", "+new=1"])
        again = composer.load_sweep_config(master, ["+controller=flacco", "+scenario=drdo",
                                                    "+new=2"])
        assert again.new == 2
    finally:
        composer.__class__ = original


def is_group(key: str) -> bool:
    return key.lstrip("+~").split("@")[0] in {"controller", "scenario", "plant",
                                               "experiment", "hydra/launcher"}


def test_one_early_check_per_override_shape():
    seeds = [["+controller=flacco", "+scenario=drdo", f"seed={s}"] for s in range(100)]
    assert representatives(seeds, is_group) == [seeds[0]]
    ctrls = [[f"+controller={c}", "+scenario=drdo", f"seed={s}"]
             for c in ("flacco", "ding") for s in range(3)]
    assert representatives(ctrls, is_group) == [ctrls[0], ctrls[3]]
    # a hydra.* value is checked against Hydra's schema: every value is its own shape
    hyd = [["+controller=flacco", "+scenario=drdo", f"hydra.job.chdir={v}"]
           for v in ("false", "maybe")]
    assert representatives(hyd, is_group) == hyd
    # a different set of keys, or a different kind of override, is a new shape
    keys = [["+controller=flacco", "seed=1"], ["+controller=flacco", "++seed=1"],
            ["+controller=flacco", "seed=1", "++scenario.duration=2"]]
    assert representatives(keys, is_group) == keys


def oacfw(*args, cwd):
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    return subprocess.run([sys.executable, "-m", "oacfw", *args], capture_output=True,
                          text=True, env=env, timeout=300, cwd=cwd)


def test_sweeps_use_the_oacfw_sweeper_from_any_working_directory(tmp_path):
    # outside the repository the hydra_plugins namespace holds only what is installed: an
    # editable install's portion is reachable through oacfw.cli.app.register_plugins only
    sweep = tmp_path / "sweep"
    proc = oacfw("-m", "+controller=baseline", "+scenario=srdo", "seed=0,1",
                 "scenario.duration=0.2", "hydra.launcher.n_jobs=1",
                 f"hydra.sweep.dir={sweep}", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    import yaml

    sweeper = yaml.safe_load((sweep / "multirun.yaml").read_text())["hydra"]["sweeper"]
    assert sweeper["_target_"] == "hydra_plugins.oacfw_sweeper.oacfw_sweeper.OacfwSweeper"
    seeds = sorted(json.loads(f.read_text())["seed"] for f in sweep.glob("*/result.json"))
    assert seeds == [0, 1]


def test_a_job_that_cannot_be_composed_stops_the_sweep_before_any_run(tmp_path):
    sweep = tmp_path / "sweep"
    proc = oacfw("-m", "+controller=baseline", "+scenario=srdo", "scenario.duration=0.2",
                 "hydra.job.chdir=false,maybe", "hydra.launcher.n_jobs=1",
                 f"hydra.sweep.dir={sweep}", cwd=tmp_path)
    assert proc.returncode != 0
    assert "maybe" in proc.stderr + proc.stdout
    assert not list(sweep.glob("*/result.json"))


def test_hydra_files_are_the_text_omegaconf_writes(composer):
    """``.hydra/*.yaml`` go through libyaml (:func:`oacfw.cli.app.to_yaml`): the text is
    OmegaConf's, for Hydra's full configs and for strings that must stay quoted."""
    from oacfw.cli.app import to_yaml

    tricky = OmegaConf.create({
        "num_strings": ["1", "1.5", "1e-3", "-2", "0x1f", ".inf", "nan"],
        "words": ["true", "False", "yes", "off", "null", "~", "", " padded ", "a: b", "#x"],
        "text": "line one\nline two\n", "unicode": "Ωmega – ü", "interp": "${seed}",
        "nested": {"empty_list": [], "empty_dict": {}, "none": None, "f": 1e-300,
                   "i": -7, "b": True, "deep": [{"k": [1, 2.5, None]}]},
    })
    configs = [tricky] + [compose("config", overrides=c, return_hydra_config=True)
                          for c in CASES]
    for cfg in configs:
        assert to_yaml(cfg) == OmegaConf.to_yaml(cfg)
    hydra_cfg = configs[-1]
    assert to_yaml(hydra_cfg.hydra.overrides.task) == OmegaConf.to_yaml(
        hydra_cfg.hydra.overrides.task)
