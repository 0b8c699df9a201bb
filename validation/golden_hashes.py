"""The golden runs' hashes (tests/test_golden.py's cases) for the code that is imported, to
compare two versions of ringbox bit for bit on the same machine (the golden test itself compares
exactly only on the CPU the hashes were recorded on, and otherwise falls back to sums).

    git worktree add /tmp/before <commit>
    PYTHONPATH=/tmp/before/src NUMBA_CACHE_DIR=/tmp/cb python validation/golden_hashes.py b.json
    PYTHONPATH=src NUMBA_CACHE_DIR=/tmp/ca python validation/golden_hashes.py a.json
    python validation/golden_hashes.py --compare b.json a.json

Run each twice with the same NUMBA_CACHE_DIR: the first run compiles afresh, the second loads
the cache, the two flavours of tests/test_golden.py (compare fresh with fresh, cached with
cached). The cases come from this checkout's tests/test_golden.py.
"""

from __future__ import annotations

import importlib.util
import json
import sys
import tempfile
from pathlib import Path

TESTS = Path(__file__).resolve().parent.parent / "tests" / "test_golden.py"
KEYS = ("timeseries", "snapshot", "carried")


def record(out: Path) -> None:
    spec = importlib.util.spec_from_file_location("golden", TESTS)
    golden = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(golden)
    import ringbox

    print(f"ringbox from {ringbox.__file__}", file=sys.stderr)
    res = {}
    with tempfile.TemporaryDirectory() as d:
        for name in sorted(golden.CASES):
            r = golden._run(name, Path(d))
            res[name] = {k: r[k] for k in KEYS}
    out.write_text(json.dumps(res, indent=1) + "\n")


def compare(a: Path, b: Path) -> int:
    x, y = json.loads(a.read_text()), json.loads(b.read_text())
    differ = [k for k in x if x[k] != y.get(k)]
    print(f"{len(x) - len(differ)} of {len(x)} cases equal bit for bit"
          + (f"; differ: {', '.join(differ)}" if differ else ""))
    return 1 if differ else 0


if __name__ == "__main__":
    if sys.argv[1:2] == ["--compare"]:
        sys.exit(compare(Path(sys.argv[2]), Path(sys.argv[3])))
    record(Path(sys.argv[1]))
