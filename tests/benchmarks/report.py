"""Print every benchmark's median and the numbers it stored in extra_info (ratios, GFLOP/s, env-steps/s)
from a pytest-benchmark JSON file: `python tests/benchmarks/report.py runs/bench.json` (`make bench`)."""

from __future__ import annotations

import json
import sys


def main(path: str) -> int:
    with open(path) as f:
        doc = json.load(f)
    print(f"{doc['machine_info'].get('cpu', {}).get('brand_raw', '?')}, {doc['datetime']}")
    for b in doc["benchmarks"]:
        extra = ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in b["extra_info"].items())
        print(f"{b['name']}: median {b['stats']['median']:.4g} s ({b['stats']['rounds']} rounds)"
              + (f"; {extra}" if extra else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1] if len(sys.argv) > 1 else "runs/bench.json"))
