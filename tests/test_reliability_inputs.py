"""Reliability, round two: what a hostile user still broke (issue 22), in one process.

Each case is in docs/reliability.md's matrix (``test_reliability_matrix_names_only_existing_tests``
checks that every test here is listed).
"""

from __future__ import annotations

import datetime as _dt

import pytest

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


class _FrozenNow(_dt.datetime):
    """``datetime`` whose ``now()`` is one fixed instant: runs started in the same second."""

    @classmethod
    def now(cls, tz=None):
        return cls(2026, 12, 20, 15, 0, 0, 123456, tzinfo=tz)


@pytest.mark.parametrize("experiment", ["suite-v1", "suite-v1-full", "paper"])
def test_experiment_sweeps_started_in_the_same_instant_get_their_own_directories(
        monkeypatch, experiment):
    import hydra.core.utils
    from hydra import compose, initialize_config_module
    from hydra.core.global_hydra import GlobalHydra

    import oacfw.cli.resolvers as resolvers
    from oacfw.cli.app import register_configs
    from oacfw.cli.help import load_registry

    register_configs(load_registry("oacfw"))
    monkeypatch.setattr(hydra.core.utils, "datetime", _FrozenNow, raising=False)
    monkeypatch.setattr(resolvers._dt, "datetime", _FrozenNow)
    GlobalHydra.instance().clear()
    try:
        with initialize_config_module("oacfw.conf", version_base="1.3"):
            dirs = [str(compose("config", [f"+experiment={experiment}"],
                                return_hydra_config=True).hydra.sweep.dir) for _ in range(2)]
    finally:
        GlobalHydra.instance().clear()
    assert dirs[0] != dirs[1], dirs
    assert all(d.startswith(f"{experiment}/2026-12-20_15-00-00") for d in dirs), dirs
