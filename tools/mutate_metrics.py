"""A small mutation check of the metric formulas and published constants (issue 14 item 12).

Each mutation replaces one line's expression in a copy of the source tree; the metric tests
then run on that copy.  A mutation the tests do not notice *survived*: a wrong formula
that no test can catch.  Usage (from the repository root)::

    .venv/bin/python tools/mutate_metrics.py                  # this tree, its tests
    .venv/bin/python tools/mutate_metrics.py --tree OLD_TREE  # e.g. `git archive <rev>`

The copy is laid out as the installed packages (``oacfw``, ``oacfw_plugins``,
``oacfw/conf``) and put first on ``PYTHONPATH``, so the installed entry points import the
mutated modules.  Mutations whose line does not exist in the tree are reported ``n/a``.
Prints one line per mutation and the survival rate; exits 1 if the unmutated tests fail.
"""

from __future__ import annotations

import argparse
import glob
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

#: (file in the installed layout, exact text, its mutation, what the mutation breaks)
MUTATIONS: tuple[tuple[str, str, str, str], ...] = (
    ("oacfw_plugins/metrics/jerk.py", "w = w if w % 2 else w + 1", "w = w if w % 2 else w - 1",
     "SG window rounding"),
    ("oacfw_plugins/metrics/jerk.py", 'savgol_filter(qd, w, polyorder, axis=0, mode="interp")',
     'savgol_filter(qd, w, polyorder + 2, axis=0, mode="interp")', "SG order"),
    ("oacfw_plugins/metrics/jerk.py", "acc = np.gradient(smooth, dt, axis=0, edge_order=2)",
     "acc = np.gradient(qd, dt, axis=0, edge_order=2)", "SG stage skipped"),
    ("oacfw_plugins/metrics/jerk.py", "jerk = np.gradient(acc, dt, axis=0, edge_order=2)",
     "jerk = np.gradient(acc, 2 * dt, axis=0, edge_order=2)", "second gradient's spacing"),
    ("oacfw_plugins/metrics/jerk.py", "rms = np.sqrt(np.mean(jerk**2, axis=0))",
     "rms = np.mean(np.abs(jerk), axis=0)", "per-joint RMS"),
    ("oacfw_plugins/metrics/jerk.py", "ratio = peak / JERK_MAX", "ratio = peak / JERK_MAX[::-1]",
     "jerk limit per joint"),
    ("oacfw/model/robot.py", "QDD_MAX = np.array([15.0, 7.5, 10.0,", "QDD_MAX = np.array([15.0, 7.0, 10.0,",
     "libfranka acceleration table"),
    ("oacfw/model/robot.py", "JERK_MAX = np.array([7500.0, 3750.0,", "JERK_MAX = np.array([7500.0, 3500.0,",
     "libfranka jerk table"),
    ("oacfw_plugins/metrics/_commanded.py", "acc = np.diff(qd_cmd, axis=0, prepend=0.0) / dt",
     "acc = np.diff(qd_cmd, axis=0, prepend=qd_cmd[:1]) / dt", "start from rest"),
    ("oacfw_plugins/metrics/_commanded.py", "over_j = np.abs(jerk) > JERK_MAX",
     "over_j = np.abs(jerk) > 2 * JERK_MAX", "jerk violation threshold"),
    ("oacfw_plugins/metrics/_commanded.py", "over_v = np.abs(qd_cmd) > qd_max",
     "over_v = np.abs(qd_cmd) >= qd_max", "velocity limit is allowed"),
    ("oacfw_plugins/metrics/_commanded.py", "nxt = q + dt * qd_cmd", "nxt = q",
     "position check ignores the command"),
    ("oacfw_plugins/metrics/safety.py", "per_step = c.min(axis=1) if has_obs",
     "per_step = c[:, 0] if has_obs", "clearance of the first obstacle only"),
    ("oacfw_plugins/metrics/safety.py", "in_coll = (per_step < 0.0) | tr.in_contact",
     "in_coll = (per_step < 0.0)", "plant contacts ignored"),
    ("oacfw_plugins/metrics/safety.py", '"ee_error_rms": float(np.sqrt(np.mean(err**2))),',
     '"ee_error_rms": float(np.mean(err)),', "RMS tracking error"),
    ("oacfw_plugins/metrics/safety.py", '"ee_error_max": float(err.max()),',
     '"ee_error_max": float(err[-1]),', "max tracking error"),
    ("oacfw_plugins/metrics/safety.py", '"max_penetration": float(max(0.0, -per_step.min()))',
     '"max_penetration": float(max(0.0, -per_step.mean()))', "penetration depth"),
    ("oacfw_plugins/metrics/safety.py",
     "stopped = (speed < p.stop_speed) & ((speed_des > p.stop_speed) | (err > p.stop_error))",
     "stopped = (speed < p.stop_speed)", "stopped while it should move"),
    ("oacfw_plugins/metrics/safety.py",
     "np.count_nonzero(at_lim[1:] & ~at_lim[:-1])", "np.count_nonzero(at_lim[1:])",
     "limit arrivals are edges"),
    ("oacfw_plugins/metrics/safety.py", '"self_collision_steps": float(np.count_nonzero(self_c < 0.0)),',
     '"self_collision_steps": float(np.count_nonzero(self_caps < 0.0)),',
     "self-collision verdict from the fat capsules"),
    ("oacfw_plugins/metrics/safety.py", 'ScalarSpec("min_clearance", "m", "higher"',
     'ScalarSpec("min_clearance", "m", "lower"', "direction of min_clearance"),
    ("oacfw_plugins/metrics/safety.py", 'ScalarSpec("path_length_error", "m", "lower"',
     'ScalarSpec("path_length_error", "m", "higher"', "direction of path_length_error"),
    ("oacfw_plugins/metrics/manipulability.py", 'ScalarSpec("manip_jumps", "events", "lower"',
     'ScalarSpec("manip_jumps", "events", "higher"', "direction of manip_jumps"),
    ("oacfw_plugins/metrics/jerk.py", 'ScalarSpec("jerk_rms", "rad/s^3", "lower"',
     'ScalarSpec("jerk_rms", "rad/s^3", "higher"', "direction of jerk_rms"),
    ("oacfw_plugins/metrics/manipulability.py",
     "w_ee = np.sqrt(np.clip(np.linalg.det(Jee @ Jee.transpose(0, 2, 1)), 0.0, None))",
     "w_ee = np.clip(np.linalg.det(Jee @ Jee.transpose(0, 2, 1)), 0.0, None)",
     "eq. 20 square root at the EE"),
    ("oacfw_plugins/metrics/manipulability.py",
     "n_jumps = int(np.count_nonzero(at_switch > self.params.jump_rel * big))",
     "n_jumps = int(np.count_nonzero(at_switch > 2 * self.params.jump_rel * big))",
     "jump threshold"),
    ("oacfw_plugins/metrics/projection.py",
     'float(np.mean(samples > self.params.threshold))',
     'float(np.mean(samples >= 0.5))', "projection above 0.9"),
    ("oacfw_plugins/metrics/virtual_constraints.py",
     "applied = np.where(active, tr.cp_mag, 0.0)", "applied = tr.cp_mag",
     "inactive constraints counted"),
    ("oacfw/controller.py", "return p.lambda0 * (1.0 - w / p.w0) ** 2 if w < p.w0 else 0.0",
     "return p.lambda0 * (1.0 - w / p.w0) if w < p.w0 else 0.0", "eq. 11 damping rule"),
    ("oacfw_plugins/controllers/_shapes.py", "return xdot_r * (d_0l - d) / (d_0l - d_r)",
     "return xdot_r * (d_0l - d) / (d_0u - d_r)", "Ding's retreat ramp"),
    ("oacfw_plugins/controllers/_shapes.py",
     "return v_max * _logistic(-alpha * (2.0 * d / d_crit - 1.0)) - v_max",
     "return v_max * _logistic(-alpha * (2.0 * d / d_crit - 0.9)) - v_max",
     "Escobedo's eq. 16 V_a"),
    ("oacfw/model/distance.py", "dist.append(res.min_distance + _POINT - radius[i])",
     "dist.append(res.min_distance + _POINT)", "obstacle radius in the ground-truth clearance"),
    # terms that act only with a moving obstacle or an engaged soft row (issue 22)
    ("oacfw_plugins/controllers/cbf.py", "b = self._gamma * h + t.along",
     "b = self._gamma * h - t.along", "CBF's dh/dt sign"),
    ("oacfw_plugins/controllers/velocity_damper.py", "(self._di - self._ds) + t.along",
     "(self._di - self._ds) - t.along", "damper's obstacle-velocity sign"),
    ("oacfw_plugins/controllers/_pairs.py",
     'along[known] = np.einsum("ij,ij->i", normal[known], v[known])',
     'along[known] = -np.einsum("ij,ij->i", normal[known], v[known])', "n . v_obs sign"),
    ("oacfw_plugins/controllers/oacfw_ref.py", "b_hard = p.gamma * (d - p.d_safe) + t.along",
     "b_hard = p.gamma * (d - p.d_safe) - t.along", "oacfw_ref R2's obstacle velocity"),
    ("oacfw_plugins/controllers/oacfw_ref.py", "h_soft = t.along - v", "h_soft = t.along + v",
     "oacfw_ref R3's retreat demand sign"),
    ("oacfw_plugins/controllers/oacfw_ref.py", "(p.d_hold - d) / (p.d_hold - p.d_full)",
     "(d - p.d_hold) / (p.d_hold - p.d_full)", "oacfw_ref's retreat below d_hold"),
    # metric defaults (issue 22)
    ("oacfw_plugins/metrics/jerk.py", "sg_window_s: float = Field(0.051,",
     "sg_window_s: float = Field(0.061,", "default SG window"),
    ("oacfw_plugins/metrics/jerk.py", "sg_polyorder: int = Field(3,",
     "sg_polyorder: int = Field(4,", "default SG order"),
    ("oacfw_plugins/metrics/manipulability.py", "        0.2, gt=0.0, description=\"a switch is",
     "        0.25, gt=0.0, description=\"a switch is", "default jump threshold"),
    ("oacfw_plugins/metrics/safety.py", "        5.0, gt=0.0, description=\"a control point",
     "        4.0, gt=0.0, description=\"a control point", "default switch speed"),
)

#: The tests a metric formula must answer to (globs; missing files are skipped).
TESTS = ("tests/test_metrics_*.py", "tests/test_metric_references.py",
         "tests/test_self_collision.py", "tests/test_robot.py", "tests/test_ding.py",
         "tests/test_escobedo.py", "tests/test_moving_obstacle_terms.py")


def _layout(tree: Path, dest: Path) -> None:
    """Copy ``tree`` (a checkout) into ``dest`` in the installed layout."""
    shutil.copytree(tree / "oacfw", dest / "oacfw", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(tree / "plugins", dest / "oacfw_plugins",
                    ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(tree / "conf", dest / "oacfw" / "conf", dirs_exist_ok=True)
    shutil.copytree(tree / "tests", dest / "tests", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(tree / "pyproject.toml", dest / "pyproject.toml")


def _pytest(dest: Path, tests: list[str]) -> bool:
    env = {**os.environ, "PYTHONPATH": str(dest), "PYTHONDONTWRITEBYTECODE": "1"}
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *tests]
    return subprocess.run(cmd, cwd=dest, env=env, capture_output=True).returncode == 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tree", default=".", help="source tree to mutate (default: this one)")
    args = ap.parse_args(argv)
    tree = Path(args.tree).resolve()
    with tempfile.TemporaryDirectory(prefix="oacfw-mutants-") as tmp:
        dest = Path(tmp)
        _layout(tree, dest)
        tests = sorted({os.path.relpath(f, dest) for g in TESTS for f in glob.glob(str(dest / g))})
        probe = subprocess.run([sys.executable, "-c", "import oacfw; print(oacfw.__file__)"],
                               cwd=dest, env={**os.environ, "PYTHONPATH": str(dest)},
                               capture_output=True, text=True).stdout.strip()
        if not probe.startswith(str(dest)):
            print(f"the copy is not imported first ({probe}); aborting", file=sys.stderr)
            return 1
        if not _pytest(dest, tests):
            print("the unmutated tests fail on this tree; aborting", file=sys.stderr)
            return 1
        killed = survived = 0
        for path, old, new, what in MUTATIONS:
            f = dest / path
            text = f.read_text() if f.exists() else ""
            if text.count(old) != 1:
                print(f"n/a       {what}")
                continue
            f.write_text(text.replace(old, new))
            try:
                caught = not _pytest(dest, tests)
            finally:
                f.write_text(text)
            killed += caught
            survived += not caught
            print(f"{'killed  ' if caught else 'SURVIVED'}  {what}", flush=True)
        n = killed + survived
        print(f"{survived} of {n} mutations survived ({100 * survived / max(n, 1):.0f} %); "
              f"tests: {' '.join(tests)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
