"""Regenerate the outputs in ``tests/data/oac_regression.npz`` after a deliberate change.

Usage (from the repository root)::

    python tools/make_oac_regression.py [--write]

The windows' *inputs* (q, obstacles, references: recorded from closed loops, see
``tests/test_oac_regression.py``) are kept; every step is replayed with today's
controllers at default parameters and the outputs (command, bounds, rows, xd, diagnostics)
are compared with the recorded ones.  The largest change of each output per window is
printed -- put it in the commit message with the reason -- and ``--write`` stores the new
outputs.  A pure refactor must print only zeros (up to ~1e-12) and needs no ``--write``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from oac_replay import DATA, OACS, OUTPUTS, SEQS, outputs, replay, window  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help="store the new outputs")
    args = ap.parse_args()
    with np.load(DATA) as z:
        golden = {k: z[k] for k in z.files}
    for name in OACS:
        for seq in SEQS:
            g = window(golden, name, seq)
            new = {k: [] for k in OUTPUTS}
            for _, _, ctrl, out in replay(name, g):
                for k, v in outputs(ctrl, out, g["G"].shape[1]).items():
                    new[k].append(v)
            changes = []
            for k in OUTPUTS:
                arr = np.array(new[k]).astype(g[k].dtype)
                if k in ("G", "h"):  # only the rows in use are outputs; keep the padding
                    rows = arr
                    arr = g[k].copy()
                    for i, m in enumerate(new["n_rows"]):
                        arr[i, :m] = rows[i, :m]
                diff = np.abs(arr.astype(float) - g[k].astype(float))
                diff[~np.isfinite(diff)] = 0.0  # inf == inf (no distance) is no change
                worst = float(diff.max()) if diff.size else 0.0
                if worst > 0.0:
                    changes.append(f"{k} {worst:.2e}")
                golden[f"{name}/{seq}/{k}"] = arr
            print(f"{name}/{seq}: " + (", ".join(changes) or "unchanged"))
    if args.write:
        np.savez_compressed(DATA, **golden)
        print(f"wrote {DATA}")


if __name__ == "__main__":
    main()
