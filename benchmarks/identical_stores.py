"""Compare two run directories bit for bit: every chunk file of every variable and
coordinate, and the store's root attributes. Used to check that a refactor leaves the
built-in examples' stores unchanged (issue 11):

    hrcmap sweep --example NAME --out REF/NAME      # with the old code
    hrcmap sweep --example NAME --out NEW/NAME      # with the new code
    python benchmarks/identical_stores.py REF NEW

Prints one line per run and exits 1 if any differs.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path


def digest(store: Path) -> dict[str, str]:
    return {str(p.relative_to(store)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(store.rglob("*")) if p.is_file() and p.name != "zarr.json"}


def attrs(store: Path) -> dict:
    a = json.loads((store / "zarr.json").read_text())["attributes"]
    a.pop("hrcmap_version", None)
    return a


def main(ref: Path, new: Path) -> int:
    bad = 0
    for run in sorted(p for p in ref.iterdir() if (p / "sweep.zarr").is_dir()):
        a, b = run / "sweep.zarr", new / run.name / "sweep.zarr"
        if not b.is_dir():
            print(f"{run.name}: missing in {new}")
            bad += 1
            continue
        da, db = digest(a), digest(b)
        diff = sorted(k for k in set(da) | set(db) if da.get(k) != db.get(k))
        same_attrs = attrs(a) == attrs(b)
        ok = not diff and same_attrs
        bad += not ok
        print(f"{run.name}: {'identical' if ok else 'DIFFERENT'} ({len(da)} chunk files"
              + (f"; differ: {', '.join(diff[:5])}" if diff else "")
              + ("" if same_attrs else "; root attributes differ") + ")")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1]), Path(sys.argv[2])))
