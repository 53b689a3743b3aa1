"""trace.npz storage policies: lossless where a metric needs it, re-scoring reproduces the
run, old (version 1) traces still load and score, unknown columns are kept exactly."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from oacfw.errors import TraceError
from oacfw.registry import default_registry
from oacfw.runner import run, score
from oacfw.trace import RunData, Trace, save_npz
from oacfw.trace_storage import as_decoded, decode, encode

DATA = Path(__file__).parent / "data"
#: A fast obstacle through the arm in 1 s: contacts, active constraints, penetration.
SPEC = {"controller": {"name": "flacco"},
        "scenario": {"name": "drdo", "params": {"duration": 1.0, "obstacle_delay": 0.0,
                                                "obstacle_speed": 1.2}}}
#: Metrics that read float32-stored columns (cp_pos, cp_dir, cp_mag, cp_dist)
#: agree with the float64 ones to this relative tolerance (docs/sweeps.md).
RTOL = 1e-5


def _metrics():
    reg = default_registry()
    return [reg.get("metric", m) for m in reg.names("metric")]


def _rescore(trace: Trace) -> dict:
    values, _, errors = score(RunData(trace), _metrics())
    assert not errors
    return values


def _assert_close(a: dict, b: dict, rtol: float) -> None:
    assert a.keys() == b.keys()
    for k in a:
        if a[k] is None or b[k] is None:
            assert a[k] is b[k] is None, k
        else:
            assert a[k] == pytest.approx(b[k], rel=rtol, abs=1e-12), k


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("storage")
    return {lay: run({**SPEC, "trace_storage": lay}, base / lay)
            for lay in ("compact", "light", "full")}, base


def test_rescoring_a_compact_trace_reproduces_the_runs_metrics_exactly(runs):
    results, base = runs
    data = RunData.load(base / "compact")
    assert data.trace.meta["trace_version"] == 2
    assert _rescore(data.trace) == results["compact"].metrics


def test_rescoring_a_light_trace_reproduces_the_runs_metrics_exactly(runs):
    """A light run scores its decoded file (float32 columns, q integrated from them); the
    metrics that need the columns it leaves out are computed from the trace in memory and
    kept in result.json only (docs/sweeps.md), where the file cannot give them again."""
    results, base = runs
    light, full = results["light"], results["full"]
    values, infos, errors = score(RunData.load(base / "light"), _metrics())
    assert set(errors) == {"projection", "virtual_constraints"} and not light.metric_errors
    lost = {k for k, i in infos.items() if i.metric in errors}
    assert {k: v for k, v in values.items() if k not in lost} == {
        k: v for k, v in light.metrics.items() if k not in lost}
    # the metrics of the left-out columns: those of the full trace, which holds them as
    # recorded (the same episode: commands do not depend on the layout)
    for k in lost:
        assert light.metrics[k] is not None and light.metrics[k] == full.metrics[k], k


def _recorded_columns(rng, n: int = 400) -> dict[str, np.ndarray]:
    """Columns as a recorder gives them: kinematic-plant q/qd/qd_cmd, float32-stored
    ones with NaNs, integers, flags, strings, a plant's own column and the ground truth."""
    dt = 1e-3
    qd = np.cumsum(rng.normal(size=(n, 7)), axis=0) * 1e-2
    q = np.zeros((n, 7))
    for k in range(1, n):
        q[k] = q[k - 1] + dt * qd[k]
    obs_vel = rng.normal(size=(n, 2, 3))
    obs_vel[5] = np.nan
    qd_cmd = np.zeros_like(qd)
    qd_cmd[:-1] = qd[1:]
    return {"t": np.arange(n) * dt, "q": q, "qd": qd, "qd_cmd": qd_cmd,
            "obs_pos": rng.normal(size=(n, 2, 3)), "obs_vel": obs_vel,
            "obs_radius": np.array([0.05, 0.1]), "cp_link": rng.integers(-1, 9, (n, 4)),
            "cp_pos": rng.normal(size=(n, 4, 3)), "cp_dir": rng.normal(size=(n, 4, 3)),
            "cp_mag": rng.random((n, 4)), "compute_us": rng.random(n) * 300,
            "cp_active": rng.random((n, 4)) < 0.5, "tau_j": rng.normal(size=(n, 7)),
            "ee_pos": rng.normal(size=(n, 3)), "ee_rot": rng.normal(size=(n, 3, 3)),
            "clearance": rng.normal(size=(n, 2)), "closest_link": rng.integers(0, 8, (n, 2)),
            "closest_point": rng.normal(size=(n, 2, 3)),
            "contact_link": np.array(["panda_link3"], dtype="U64")}


def test_the_in_memory_stored_trace_equals_decoding_the_file_bit_for_bit(rng):
    """What a compact run scores without decoding its file is what decoding gives."""
    cols = _recorded_columns(rng)
    same = as_decoded(cols, "compact")
    assert same is not None
    got, dropped = same
    enc = encode(cols, 1e-3, "compact")
    out, pending, gone = decode(dict(enc.arrays), enc.columns, 1e-3)
    assert dropped == gone == []
    assert set(pending) == {"ground_truth"}
    for key in pending["ground_truth"].keys:
        assert got[key] is cols[key]  # derived: recomputed from exact q, obs_pos, radius
    assert set(got) == set(out) | set(pending["ground_truth"].keys)
    for key, a in out.items():
        assert got[key].dtype == a.dtype and got[key].shape == a.shape, key
        assert got[key].tobytes() == a.tobytes(), key  # bit patterns, NaNs included
    assert not np.array_equal(got["cp_dir"], cols["cp_dir"])  # float32-rounded, as stored


def test_trace_files_are_plain_npz_archives_that_np_load_reads_back(rng, tmp_path):
    arrays = {"q": rng.normal(size=(50, 7)), "cp_link": rng.integers(-1, 9, (50, 4)),
              "names": np.array(["panda_link2-panda_link6"], dtype="U64"),
              "meta": np.array(json.dumps({"dt": 1e-3}))}
    save_npz(tmp_path / "a.npz", arrays)
    np.savez_compressed(tmp_path / "b.npz", **arrays)
    with np.load(tmp_path / "a.npz", allow_pickle=False) as a, np.load(tmp_path / "b.npz") as b:
        assert a.files == b.files
        for key in a.files:
            assert a[key].dtype == b[key].dtype and a[key].tobytes() == b[key].tobytes()


def test_a_layout_restoring_columns_from_float32_ones_is_decoded_not_shortcut(rng):
    """light stores qd as float32 and integrates q from it: only decoding says what q is."""
    assert as_decoded(_recorded_columns(rng), "light") is None


def test_compact_and_full_traces_of_the_same_run_score_alike(runs):
    results, base = runs
    full, compact = Trace.load(base / "full" / "trace.npz"), Trace.load(
        base / "compact" / "trace.npz")
    assert full.meta["trace_version"] == 1
    # lossless columns are bit-identical, the derived ground truth too
    for key in ("t", "q", "qd", "qd_cmd", "obs_pos", "ee_rot_des", "cp_link", "status",
                "ee_pos", "ee_rot", "clearance", "closest_link", "closest_point"):
        np.testing.assert_array_equal(compact[key], full[key], err_msg=key)
        assert compact[key].dtype == full[key].dtype, key
    np.testing.assert_allclose(compact.cp_pos, full.cp_pos, rtol=2**-23)
    _assert_close(_rescore(compact), _rescore(full), RTOL)
    assert any(v for k, v in results["full"].metrics.items() if k.startswith("collision"))
    size = {lay: (base / lay / "trace.npz").stat().st_size for lay in ("compact", "full")}
    assert size["compact"] < size["full"] / 3.5


def test_a_version_1_trace_written_before_the_storage_policies_loads_and_rescores():
    """A real trace.npz (and result.json) written by oacfw before trace_version 2."""
    run_dir = DATA / "trace_v1_ding_drdo"
    data = RunData.load(run_dir)
    assert data.trace.meta["trace_version"] == 1
    old = _rescore(data.trace)
    assert old["min_clearance"] == data.result.metrics["min_clearance"]
    assert old["collision_steps"] == data.result.metrics["collision_steps"] > 0


def test_converting_an_old_trace_to_compact_keeps_its_metrics(tmp_path):
    old = Trace.load(DATA / "trace_v1_ding_drdo" / "trace.npz")
    old.save(tmp_path / "trace.npz", "compact")
    new = Trace.load(tmp_path / "trace.npz")
    _assert_close(_rescore(new), _rescore(old), RTOL)
    np.testing.assert_array_equal(new.clearance, old.clearance)


def test_light_traces_drop_the_control_point_columns_with_a_clear_error(runs, tmp_path):
    _, base = runs
    full = Trace.load(base / "full" / "trace.npz")
    full.save(tmp_path / "light.npz", "light")
    light = Trace.load(tmp_path / "light.npz")
    assert (tmp_path / "light.npz").stat().st_size < (base / "compact" / "trace.npz").stat(
    ).st_size / 1.8
    with pytest.raises(TraceError, match="'cp_dir' was not stored .*'light'"):
        light.cp_dir
    values, _, errors = score(RunData(light), _metrics())
    assert set(errors) == {"projection", "virtual_constraints"}
    ref = _rescore(full)
    for k in ("min_clearance", "collision_steps", "jerk_peak", "ee_error_max", "cp_switches",
              "cp_manip_min"):
        assert values[k] == pytest.approx(ref[k], rel=RTOL), k


def test_a_column_without_a_policy_is_stored_exactly_and_integers_shrink(rng):
    n = 300
    cols = {"t": np.arange(n) * 1e-3, "q": rng.normal(size=(n, 7)),
            "qd": rng.normal(size=(n, 7)), "qd_cmd": rng.normal(size=(n, 7)),
            "tau_measured": rng.normal(size=(n, 7)) * 1e3,  # a plant's own new column
            "gripper_state": rng.integers(0, 3, n), "cp_link": rng.integers(-1, 9, (n, 4)),
            "cp_pos": rng.normal(size=(n, 4, 3)), "flags": rng.random((n, 2)) < 0.5}
    enc = encode(cols, 1e-3)
    assert enc.arrays["gripper_state"].dtype == np.int8
    # q, qd_cmd do not follow the kinematic prediction here: the residual restores them
    out, pending, dropped = decode({**enc.arrays}, enc.columns, 1e-3)
    assert not pending and not dropped
    for key, a in cols.items():
        assert out[key].dtype == a.dtype and out[key].shape == a.shape, key
        if key == "cp_pos":
            np.testing.assert_allclose(out[key], a, rtol=2**-24)
        else:
            np.testing.assert_array_equal(out[key], a, err_msg=key)


def test_a_trace_version_this_oacfw_cannot_read_is_rejected_by_name(tmp_path):
    shutil.copy(DATA / "trace_v1_ding_drdo" / "trace.npz", tmp_path / "trace.npz")
    with np.load(tmp_path / "trace.npz") as f:
        arrays = {k: f[k] for k in f.files}
    arrays["meta"] = np.array(json.dumps({**json.loads(str(arrays["meta"])),
                                          "trace_version": 7}))
    np.savez_compressed(tmp_path / "trace.npz", **arrays)
    with pytest.raises(TraceError, match="trace_version 7, this oacfw reads 1, 2"):
        Trace.load(tmp_path / "trace.npz")
