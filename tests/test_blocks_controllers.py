"""oacfw_ref's claims, as the docs' generated blocks count them."""

from oacfw.reporting.blocks_controllers import _claims


def _v(clear_steps=0, self_steps=0, acc=0, jerk=0, jumps=0, err=0.01):
    return {"collision_steps": clear_steps, "self_collision_steps": self_steps,
            "cmd_acc_violations": acc, "cmd_jerk_violations": jerk, "cp_switches": jumps,
            "ee_error_rms": err}


def test_all_four_claims_hold_when_oacfw_ref_is_free_smooth_and_tracks_best():
    c = _claims({"oacfw_ref": _v(err=0.01), "ding": _v(err=0.02), "flacco": _v(3, err=0.001)})
    assert c.verdict == (True, True, True, False)  # flacco tracks better (while colliding)
    assert (c.best, c.best_by, c.n_free) == (0.001, "flacco", 2)


def test_collision_counts_only_where_another_controller_stayed_free():
    everyone_hits = _claims({"oacfw_ref": _v(5), "ding": _v(0, 2), "baseline": _v(9)})
    assert everyone_hits.free and everyone_hits.n_free == 0
    only_ref_hits = _claims({"oacfw_ref": _v(0, 1), "escobedo": _v()})
    assert not only_ref_hits.free


def test_violations_and_jumps_are_summed_and_any_fails_the_claim():
    c = _claims({"oacfw_ref": _v(acc=2, jerk=3, jumps=1)})
    assert (c.violations, c.jumps) == (5, 1)
    assert c.verdict[1:3] == (False, False)
    assert c.tracking  # no paper controller on the scene: nothing to lose against
