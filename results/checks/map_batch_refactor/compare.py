"""Compares two dumps of dump.py (before and after a change): per array, identical or the largest
difference, with each side's sha256; writes compare.json with provenance.

    python results/checks/map_batch_refactor/compare.py BEFORE.npz AFTER.npz OUT.json [NAME]
"""
import hashlib
import sys

import numpy as np

from relay_mjx import provenance

a, b = np.load(sys.argv[1]), np.load(sys.argv[2])
rows = {}
for k in a.files:
  x, y = a[k], b[k]
  rows[k] = dict(identical=bool(x.shape == y.shape and np.array_equal(x, y)),
                 max_abs_diff=float(np.abs(x - y).max()) if x.shape == y.shape else None,
                 sha256_before=hashlib.sha256(x.tobytes()).hexdigest(),
                 sha256_after=hashlib.sha256(y.tobytes()).hexdigest())
provenance.write_json(sys.argv[3], dict(
    name=sys.argv[4] if len(sys.argv) > 4 else "map_batch_refactor", before=sys.argv[1], after=sys.argv[2],
    all_identical=all(r["identical"] for r in rows.values()), arrays=rows,
    **provenance.provenance(" ".join(["python"] + sys.argv))))
print("all identical:", all(r["identical"] for r in rows.values()))
