#!/usr/bin/env python3
"""Digest of a cdp pyramid file's tables (meta's created_at left out): one line per table."""
import hashlib, sqlite3, sys

def digest(path):
    c = sqlite3.connect(path)
    out = {}
    tables = [r[0] for r in c.execute("SELECT name FROM sqlite_master WHERE type='table' ORDER BY name")]
    for t in tables:
        if "_rtree_" in t:  # the R*Tree's shadow tables hold node layouts
            continue
        h = hashlib.sha256()
        q = f"SELECT * FROM {t}"
        if t == "meta":
            q += " WHERE key != 'created_at' ORDER BY key"
        else:
            q += " ORDER BY 1" + (", 2" if t == "footprint" else "")
        n = 0
        for row in c.execute(q):
            h.update(repr(row).encode()); n += 1
        out[t] = (n, h.hexdigest()[:16])
    return out

if __name__ == "__main__":
    ds = [digest(p) for p in sys.argv[1:]]
    for t in ds[0]:
        vals = [d.get(t) for d in ds]
        same = all(v == vals[0] for v in vals)
        print(f"{'same' if same else 'DIFF'} {t}: {vals}")
    sys.exit(0 if all(d == ds[0] for d in ds) else 1)
