"""Compare two run directories bit for bit: every chunk file of every variable and
coordinate, and the store's root attributes. Used to check that a refactor leaves the
built-in examples' stores unchanged (issue 11), and that one-worker, N-worker and Dask
runs write the same bytes (issue 13):

    hrcmap sweep --example NAME --out REF/NAME      # with the old code
    hrcmap sweep --example NAME --out NEW/NAME      # with the new code
    python benchmarks/identical_stores.py REF NEW [--values]

Chunk files are only comparable between stores whose arrays declare the same codecs
(hrcmap 0.1 wrote zstd, new stores blosc-lz4; each array's zarr.json says which). Where a
variable's codecs differ the script says so and compares its decoded values instead
(NaN equal to NaN): with ``--values`` such a run passes when every value is the same,
without it (the default: byte identity) it fails. Prints one line per run and exits 1 if
any differs.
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


def codecs(store: Path) -> dict[str, list]:
    """Each array's codec chain (names and configurations), as its zarr.json declares it."""
    return {p.parent.name: json.loads(p.read_text()).get("codecs")
            for p in sorted(store.glob("*/zarr.json"))}


def same_values(a: Path, b: Path, name: str) -> bool:
    import numpy as np
    import zarr

    x, y = zarr.open_array(a / name, mode="r")[...], zarr.open_array(b / name, mode="r")[...]
    return x.dtype == y.dtype and x.shape == y.shape and np.array_equal(
        x, y, equal_nan=x.dtype.kind in "fc")


def main(ref: Path, new: Path, values: bool = False) -> int:
    bad = 0
    for run in sorted(p for p in ref.iterdir() if (p / "sweep.zarr").is_dir()):
        a, b = run / "sweep.zarr", new / run.name / "sweep.zarr"
        if not b.is_dir():
            print(f"{run.name}: missing in {new}")
            bad += 1
            continue
        ca, cb = codecs(a), codecs(b)
        recoded = sorted(n for n in ca if n in cb and ca[n] != cb[n])
        da, db = digest(a), digest(b)
        diff = sorted(k for k in set(da) | set(db) if da.get(k) != db.get(k)
                      and k.split("/")[0] not in recoded)
        diff += sorted(f"{n} (no such variable)" for n in set(ca) ^ set(cb))
        changed = [n for n in recoded if not same_values(a, b, n)]
        same_attrs = attrs(a) == attrs(b)
        ok = not diff and not changed and same_attrs and (values or not recoded)
        bad += not ok
        note = ""
        if recoded:
            names = lambda c: "+".join(x["name"] for x in c)  # noqa: E731
            note = (f"; {len(recoded)} variable(s) with other codecs ({names(ca[recoded[0]])}"
                    f" vs {names(cb[recoded[0]])}): "
                    + (f"values differ: {', '.join(changed[:5])}" if changed
                       else "same values, other bytes"))
        verdict = "DIFFERENT" if not ok else "same values" if recoded else "identical"
        print(f"{run.name}: {verdict} ({len(da)} chunk files"
              + (f"; differ: {', '.join(diff[:5])}" if diff else "")
              + ("" if same_attrs else "; root attributes differ") + note + ")")
    return 1 if bad else 0


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if a != "--values"]
    sys.exit(main(Path(args[0]), Path(args[1]), values="--values" in sys.argv[1:]))
