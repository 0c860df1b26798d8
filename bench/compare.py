"""Compare two ``gpuskin bench --json`` reports, case by case.

    gpuskin bench --json --out before.json
    ... change something ...
    gpuskin bench --json --out after.json
    python bench/compare.py before.json after.json

For every case in both reports: the two medians, after/before, and a verdict.
A change counts only when the two runs' interquartile ranges do not overlap
(otherwise it is within what the machine's noise moves a median); the ratios
of each report are listed side by side. Exit status 0 always: this is a report,
not a gate (speed never fails a test here).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _quartiles(r: dict) -> tuple[float, float]:
    """(q1, q3) of a result, from its median and IQR (the report keeps no samples)."""
    half = r.get("iqr_ms", 0.0) / 2.0
    return r["median_ms"] - half, r["median_ms"] + half


def verdict(before: dict, after: dict) -> str:
    b1, b3 = _quartiles(before)
    a1, a3 = _quartiles(after)
    if a3 < b1:
        return "faster"
    if a1 > b3:
        return "slower"
    return "same"


def compare(before: dict, after: dict) -> str:
    lines = []
    for label, rep in (("before", before), ("after", after)):
        m = rep.get("machine", {})
        lines.append(f"{label}: {m.get('renderer', '?')}; {m.get('cpu', '?')} x{m.get('cores')}; "
                     f"LP_NUM_THREADS={m.get('LP_NUM_THREADS') or 'unset'}; "
                     f"load {(m.get('load_average') or ['?'])[0]}")
    lines += ["", f"{'case':<40}{'before ms':>11}{'after ms':>11}{'after/before':>14}  verdict"]
    rb, ra = before["results"], after["results"]
    for name in rb:
        if name not in ra:
            continue
        b, a = rb[name], ra[name]
        lines.append(f"{name:<40}{b['median_ms']:>11.4f}{a['median_ms']:>11.4f}"
                     f"{a['median_ms'] / b['median_ms']:>14.2f}  {verdict(b, a)}")
    lines += ["", f"{'ratio':<50}{'before':>9}{'after':>9}"]
    for key, v in before.get("ratios", {}).items():
        if key in after.get("ratios", {}):
            lines.append(f"{key:<50}{v:>9.2f}{after['ratios'][key]:>9.2f}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("before", type=Path)
    ap.add_argument("after", type=Path)
    args = ap.parse_args(argv)
    print(compare(json.loads(args.before.read_text()), json.loads(args.after.read_text())))
    return 0


if __name__ == "__main__":
    sys.exit(main())
