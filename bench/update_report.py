"""Rewrite the generated tables of bench/README.md from a ``gpuskin bench --json`` report.

    gpuskin bench --json --out bench/results/llvmpipe.json
    python bench/plot_scale.py bench/results/llvmpipe.json
    python bench/update_report.py bench/results/llvmpipe.json

Only the text between ``<!-- results:begin -->`` and ``<!-- results:end -->`` is
replaced; the prose around it (what each case measures, the analysis of the
targets) is written by hand.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from engine.benchmarks.collector import format_ms

HERE = Path(__file__).resolve().parent
BEGIN, END = "<!-- results:begin -->", "<!-- results:end -->"
SWEEP_BEGIN, SWEEP_END = "<!-- sweep:begin -->", "<!-- sweep:end -->"

MAIN_CASES = ("floor", "gpu_skin", "cpu_skin", "cpu_skin_upload", "frame_gpu", "frame_cpu",
              "frame_static", "pose", "pose_table", "peer_lbs", "peer_lbs_torch")


def markdown(report: dict, name: str) -> str:
    m = report["machine"]
    sc = report.get("scene", {})
    res = report["results"]
    worst_error = max([r["max_error_vs_cpu"] for r in res.values() if "max_error_vs_cpu" in r]
                      or [0.0])
    out = [
        f"Measured with `{name}`: {m.get('cpu')}, {m.get('cores')} cores; "
        f"renderer `{m.get('renderer')}`, GL `{m.get('gl_version')}`; "
        f"numpy {m.get('numpy')}" + (f", torch {m['torch']}" if m.get("torch") else "")
        + f"; Python {m.get('python')}; LP_NUM_THREADS "
        f"{m.get('LP_NUM_THREADS') or 'unset (llvmpipe uses every core)'}; 1-minute load "
        f"average {(m.get('load_average') or ['?'])[0]} at the start, "
        f"{(report.get('load_average_end') or ['?'])[0]} at the end.",
        "",
        f"Scene: the demo, {sc.get('triangles')} triangles, {sc.get('vertices')} vertices, "
        f"{sc.get('characters')} characters in {sc.get('batches')} batches, "
        f"{sc.get('skinned_vertices')} skinned vertices ({sc.get('skinned_triangles')} skinned "
        f"triangles). The whole run took {report.get('elapsed_s', 0):.0f} s.",
        "",
        "Before any timing, every compute-pass output (demo and scale points) was read back "
        f"and compared with the numpy path: largest difference {worst_error:.1e} of the "
        "scene's extent.",
        "",
        "| case | median ms | min | max | spread | n |",
        "| --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    for case in MAIN_CASES:
        r = res.get(case)
        if r is None:
            continue
        label = case
        if "median_us" in r:
            label += f" (per character: {r['median_us']:.1f} us)"
        out.append(f"| {label} | {format_ms(r['median_ms'])} | {format_ms(r['min_ms'])} | "
                   f"{format_ms(r['max_ms'])} | {100 * r['spread']:.0f}% | {r['repeats']} |")
    loaders = [k for k in res if k.startswith(("load_obj", "load_bvh"))]
    if loaders:
        out += ["", "| loader | median ms | min | max | input |",
                "| --- | ---: | ---: | ---: | --- |"]
        for k in loaders:
            r = res[k]
            what = (f"{r.get('file_mb', 0):.1f} MB, {r.get('triangles', r.get('frames'))} "
                    + ("triangles" if k.startswith("load_obj") else "frames"))
            out.append(f"| {k} | {format_ms(r['median_ms'])} | {format_ms(r['min_ms'])} | "
                       f"{format_ms(r['max_ms'])} | {what} |")
    if report.get("scale"):
        out += ["", "| scale point | characters | skinned vertices | floor ms | gpu_skin ms | "
                "cpu_skin ms | pose us per character |",
                "| --- | ---: | ---: | ---: | ---: | ---: | ---: |"]
        s = report["scale"]
        pts = {p["label"]: p for p in s.get("gpu_skin", {}).get("points", [])}
        for lab, p in pts.items():
            g = res.get(f"scale.gpu_skin.{lab}", {})
            row = [lab, str(g.get("characters", "")), str(p["vertices"])]
            for path in ("floor", "gpu_skin", "cpu_skin"):
                q = {x["label"]: x for x in s.get(path, {}).get("points", [])}.get(lab)
                row.append(format_ms(q["median_ms"]) if q else "")
            pose = res.get(f"scale.pose.{lab}")
            row.append(f"{pose['median_us']:.1f}" if pose and "median_us" in pose else "")
            out.append("| " + " | ".join(row) + " |")
        out += ["", "| linear fit | ms per million vertices | intercept ms | R² | worst residual |",
                "| --- | ---: | ---: | ---: | ---: |"]
        for path, v in s.items():
            if "slope_ms_per_mvert" in v:
                out.append(f"| {path} | {v['slope_ms_per_mvert']:.2f} | {v['intercept_ms']:.3f} | "
                           f"{v['r2']:.4f} | {100 * v['max_rel_residual']:.0f}% |")
    out += ["", "| ratio (this run) | of medians | of minima | target |",
            "| --- | ---: | ---: | --- |"]
    targets = report.get("targets", {})
    mins = report.get("ratios_min", {})
    for k, v in report["ratios"].items():
        t = targets.get(k)
        mark = f"{t['target']}: **{'met' if t['met'] else 'missed'}**" if t else ""
        m = f"{mins[k]:.2f}" if k in mins else ""
        out.append(f"| {k} | {v:.2f} | {m} | {mark} |")
    for k in ("pose_us", "scale.gpu_skin.r2", "scale.cpu_skin.r2"):
        t = targets.get(k)
        if t:
            out.append(f"| {k} | {t['value']:.3f} | | {t['target']}: "
                       f"**{'met' if t['met'] else 'missed'}** |")
    return "\n".join(out)


def sweep_markdown(sweep: dict) -> str:
    """The table of a ``bench/sweep.py --out`` file: one row per thread count and config."""
    out = [f"Median of {sweep['rounds']} rounds (each the median of {sweep['repeat']} "
           "alternated samples in a fresh process); min: the fastest sample of all rounds.",
           "",
           "| LP_NUM_THREADS | config | median ms | min ms | / floor |",
           "| ---: | --- | ---: | ---: | ---: |"]
    for row in sweep["rows"]:
        res = row["results"]
        floor = res["floor"]["median_ms"]
        for name, r in res.items():
            if name == "floor":
                continue
            rel = f"{r['median_ms'] / floor:.1f}" if name.startswith("gpu_skin") else ""
            out.append(f"| {row['LP_NUM_THREADS']} | {name} | {format_ms(r['median_ms'])} | "
                       f"{format_ms(r['min_ms'])} | {rel} |")
        out.append(f"| {row['LP_NUM_THREADS']} | floor | {format_ms(floor)} | "
                   f"{format_ms(res['floor']['min_ms'])} | 1 |")
    return "\n".join(out)


def _replace(text: str, begin: str, end: str, body: str, where: Path) -> str:
    if begin not in text or end not in text:
        raise SystemExit(f"{where}: no {begin} ... {end} section")
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    return f"{head}{begin}\n{body}\n{end}{tail}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("report", type=Path, nargs="?", default=HERE / "results" / "llvmpipe.json")
    ap.add_argument("--readme", type=Path, default=HERE / "README.md")
    ap.add_argument("--sweep", type=Path, default=HERE / "results" / "sweep.json",
                    help="bench/sweep.py --out file, rendered where the README has a sweep "
                         "section (skipped when the file does not exist)")
    args = ap.parse_args(argv)
    report = json.loads(args.report.read_text())
    text = args.readme.read_text()
    name = "gpuskin bench --quick" if report.get("quick") else "gpuskin bench"
    text = _replace(text, BEGIN, END, markdown(report, name), args.readme)
    if args.sweep.exists() and SWEEP_BEGIN in text:
        sweep = json.loads(args.sweep.read_text())
        text = _replace(text, SWEEP_BEGIN, SWEEP_END, sweep_markdown(sweep), args.readme)
    args.readme.write_text(text)
    print(f"updated {args.readme}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
