"""Synthetic traces for metric tests: every trace column, filled with neutral defaults."""

from __future__ import annotations

import json

import numpy as np

from oacfw.robot import Q_READY
from oacfw.trace import TRACE_VERSION, RunData, Trace


def make_trace(T: int, dt: float = 1e-3, K: int = 0, N: int = 1, **cols) -> Trace:
    """A :class:`Trace` of ``T`` steps; ``cols`` override columns (see oacfw.trace)."""
    z = np.zeros
    a = {
        "t": np.arange(T) * dt, "q": np.tile(Q_READY, (T, 1)), "qd": z((T, 7)),
        "qd_cmd": z((T, 7)), "ee_pos": z((T, 3)), "ee_pos_des": z((T, 3)),
        "ee_rot": np.tile(np.eye(3), (T, 1, 1)), "ee_rot_des": np.tile(np.eye(3), (T, 1, 1)),
        "obs_pos": z((T, N, 3)), "obs_vel": z((T, N, 3)), "obs_visible": np.ones((T, N), bool),
        "obs_radius": z(N), "clearance": np.ones((T, N)),
        "closest_link": np.ones((T, N), np.int64), "closest_point": z((T, N, 3)),
        "cp_link": np.full((T, K), -1, np.int64), "cp_pos": z((T, K, 3)),
        "cp_dir": z((T, K, 3)), "cp_mag": z((T, K)), "cp_dist": np.full((T, K), np.inf),
        "cp_obs": np.full((T, K), -1, np.int64), "cp_active": z((T, K), bool),
        "n_rows": z(T, np.int64), "n_rows_active": z(T, np.int64),
        "bounds_active": z((T, 7), bool), "status": z(T, np.int64),
        "iterations": z(T, np.int64), "in_contact": z(T, bool), "self_collision": z(T, bool),
        "self_clearance": np.ones(T), "self_pair": z(T, np.int64),
        "self_clearance_capsule": np.ones(T), "self_pair_names": np.array(["a-b"], "U64"),
        "compute_us": np.full(T, 100.0), "contact_step": z(0, np.int64),
        "contact_link": z(0, "U64"), "contact_other": z(0, "U64"),
    }
    for k, v in cols.items():
        if k not in a:
            raise KeyError(f"unknown trace column {k}")
        a[k] = np.asarray(v)
    a["meta"] = np.array(json.dumps({"dt": dt, "trace_version": TRACE_VERSION}))
    return Trace(a)


def run_of(trace: Trace) -> RunData:
    return RunData(trace)
