"""Record ill-conditioned QPs from real oacfw runs into ``tests/data/qp_ill_conditioned.npz``.

Usage (from the repository root)::

    python tools/record_qp_problems.py

Runs the paper's scenarios with the controllers whose QPs have a flat null space
(``H = J^T J + 1e-6 I``: curvature 1e-6 along the 4 null-space directions of the 3-D task),
records every QP they solve, and keeps, per run, the ``PER_RUN`` problems on which PIQP with
its *default* duality-gap tolerance (``eps_duality_gap_abs`` 1e-8, the setting before
issue 14) lands farthest from the exact minimiser (at least 100 ms apart).  The exact
minimiser is the certified KKT point of :func:`exact_qp` (numpy; see
``tests/test_qp.py``).  The file holds ``H (P, 7, 7)``, ``c (P, 7)``, ``lb, ub (P, 7)``,
``G (P, MAX_ROWS, 7)`` and ``h (P, MAX_ROWS)`` padded with zeros, ``m (P,)`` rows in use,
``x (P, 7)`` the exact minimisers, ``source (P,)`` "controller/scenario/step" labels.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import piqp

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from kkt_reference import exact_qp  # noqa: E402

from oacfw import qp as qpmod  # noqa: E402
from oacfw.runner import run  # noqa: E402

RUNS = (("ding", "srdo"), ("flacco", "drdo"), ("ding", "drdo"), ("escobedo", "srdo"),
        ("baseline", "drdo"))
PER_RUN = 6
MAX_ROWS = 6
OUT = ROOT / "tests" / "data" / "qp_ill_conditioned.npz"


def _record(controller: str, scenario: str) -> list[tuple]:
    seen: list[tuple] = []
    original = qpmod.QP.solve

    def solve(self, H, c, lb, ub, m=0):
        seen.append((H.copy(), c.copy(), lb.copy(), ub.copy(), self.G[:m].copy(),
                     self.h[:m].copy()))
        return original(self, H, c, lb, ub, m)

    qpmod.QP.solve = solve
    try:
        run({"controller": {"name": controller}, "scenario": {"name": scenario},
             "save_trace": False, "metrics": []})
    finally:
        qpmod.QP.solve = original
    return seen


def _piqp_default_gap(H, c, lb, ub, G, h) -> np.ndarray:
    s = piqp.DenseSolver()
    s.settings.verbose = False
    s.settings.eps_abs, s.settings.eps_rel, s.settings.preconditioner_iter = 1e-9, 0.0, 0
    m = G.shape[0]
    if m:
        s.setup(H, c, None, None, G, np.full(m, -np.inf), h, lb, ub)
    else:
        s.setup(H, c, None, None, None, None, None, lb, ub)
    s.solve()
    return np.array(s.result.x)


def main() -> None:
    keep: dict[str, list] = {k: [] for k in ("H", "c", "lb", "ub", "G", "h", "m", "x",
                                             "source")}
    for controller, scenario in RUNS:
        problems = _record(controller, scenario)
        scored = []
        for step in range(0, len(problems), 10):
            H, c, lb, ub, G, h = problems[step]
            x = exact_qp(H, c, lb, ub, G, h)
            if x is None:
                continue
            err = float(np.abs(np.clip(_piqp_default_gap(H, c, lb, ub, G, h), lb, ub) - x).max())
            scored.append((err, step, x))
        scored.sort(key=lambda e: -e[0])
        chosen: list[int] = []
        for err, step, x in scored:
            if len(chosen) == PER_RUN:
                break
            if any(abs(step - s) < 100 for s in chosen):
                continue
            chosen.append(step)
            H, c, lb, ub, G, h = problems[step]
            Gp, hp = np.zeros((MAX_ROWS, 7)), np.zeros(MAX_ROWS)
            Gp[:G.shape[0]], hp[:G.shape[0]] = G, h
            for k, v in zip(keep, (H, c, lb, ub, Gp, hp, G.shape[0], x,
                                   f"{controller}/{scenario}/{step}")):
                keep[k].append(v)
            print(f"{controller}/{scenario} step {step}: default-gap error {err:.2e} rad/s, "
                  f"{G.shape[0]} rows, min eig(H) {np.linalg.eigvalsh(H)[0]:.1e}")
    np.savez_compressed(OUT, **{k: np.array(v) for k, v in keep.items()})
    print(f"wrote {OUT} ({len(keep['m'])} problems)")


if __name__ == "__main__":
    main()
