"""Plot the scale case of a ``gpuskin bench --json`` report.

    gpuskin bench --json --out bench/results/llvmpipe.json
    python bench/plot_scale.py bench/results/llvmpipe.json -o bench/scale.png

Left: milliseconds against skinned vertices for gpu_skin, cpu_skin and the
floor, each with its least-squares line (the slope is the cost per million
vertices) and the interquartile range as bars. Right: milliseconds per million
vertices at each point, which is flat where the cost is linear. Needs matplotlib
(the ``bench`` extra).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent

STYLE = {
    "gpu_skin": ("GPU compute pass", "tab:blue", "o"),
    "cpu_skin": ("numpy CPU path", "tab:orange", "s"),
    "floor": ("memory floor (numpy copy, 48 B/vertex)", "tab:gray", "^"),
}


def plot(report: dict, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scale = report.get("scale")
    if not scale:
        raise SystemExit("the report has no scale case (run gpuskin bench with the scale case)")
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4.3))
    for path, (label, color, marker) in STYLE.items():
        s = scale.get(path)
        if not s:
            continue
        x = [p["vertices"] / 1e6 for p in s["points"]]
        y = [p["median_ms"] for p in s["points"]]
        # Bars: the interquartile range around the median (min/max are one-sample events).
        lo = [min(p.get("iqr_ms", 0.0) / 2, p["median_ms"] - p["min_ms"]) for p in s["points"]]
        hi = [p.get("iqr_ms", 0.0) / 2 for p in s["points"]]
        ax.errorbar(x, y, yerr=[lo, hi], fmt=marker, color=color, capsize=3,
                    label=f"{label}: {s.get('slope_ms_per_mvert', float('nan')):.1f} ms/M"
                          f" (R² {s.get('r2', float('nan')):.4f})")
        if "slope_ms_per_mvert" in s:
            xs = [0.0, max(x)]
            ax.plot(xs, [s["intercept_ms"] + s["slope_ms_per_mvert"] * v for v in xs],
                    color=color, lw=1, alpha=0.7)
        ax2.plot(x, [p["ms_per_mvert"] for p in s["points"]], marker=marker, color=color,
                 label=label)
        for p, xv in zip(s["points"], x, strict=True):
            if path == "gpu_skin":
                ax2.annotate(f"{p['label']} tris", (xv, p["ms_per_mvert"]), fontsize=7,
                             textcoords="offset points", xytext=(3, 5))
    ax.set_xlabel("skinned vertices (millions)")
    ax.set_ylabel("median ms per frame (bars: interquartile range)")
    ax.set_title("cost against scene size")
    ax.legend(fontsize=7.5, loc="upper left")
    ax.grid(alpha=0.3)
    ax2.set_xscale("log")
    ax2.set_xlabel("skinned vertices (millions, log)")
    ax2.set_ylabel("ms per million vertices")
    ax2.set_title("cost per vertex (flat = linear)")
    ax2.set_ylim(bottom=0)
    ax2.grid(alpha=0.3, which="both")
    m = report.get("machine", {})
    fig.suptitle(f"gpuskin scale: {m.get('renderer', '?')}, Mesa {m.get('mesa', '?')}, "
                 f"{m.get('cpu', '?')} x{m.get('cores', '?')}", fontsize=9)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("report", type=Path, nargs="?", default=HERE / "results" / "llvmpipe.json")
    ap.add_argument("-o", "--out", type=Path, default=HERE / "scale.png")
    args = ap.parse_args(argv)
    plot(json.loads(args.report.read_text()), args.out)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
