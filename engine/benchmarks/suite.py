"""Running the cases through the collector, and what comes out: JSON, ratios, a table."""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from engine.benchmarks.cases import CASES, BenchEnv, scene_facts
from engine.benchmarks.collector import Collector, Result, format_ms, machine_info, ratio

log = logging.getLogger(__name__)

#: The ratios reported, numerator / denominator, each from this run's medians.
RATIOS: tuple[tuple[str, str], ...] = (
    ("gpu_skin", "floor"),
    ("cpu_skin", "floor"),
    ("cpu_skin_upload", "floor"),
    ("cpu_skin_upload", "gpu_skin"),
    ("cpu_skin", "gpu_skin"),
    ("frame_gpu", "frame_static"),
    ("frame_cpu", "frame_static"),
    ("frame_cpu", "frame_gpu"),
    ("frame_view", "frame_naive"),
    ("frame_view_orbit", "frame_naive_orbit"),
    ("peer_lbs", "gpu_skin"),
    ("peer_lbs", "cpu_skin"),
    ("peer_lbs_torch", "gpu_skin"),
    ("peer_lbs_torch", "cpu_skin"),
    ("load_obj.tinyobjloader", "load_obj"),
    ("load_obj.trimesh", "load_obj"),
    ("load_bvh.bvhio", "load_bvh"),
    ("load_bvh.pybvh", "load_bvh"),
    ("load_bvh.pybvh+positions", "load_bvh.gpuskin+world"),
    ("gpu_skin", "gpu_copy"),
    ("gpu_skin_lbs4", "gpu_copy"),
    ("gpu_skin_dqs4", "gpu_copy"),
    ("gpu_skin_lbs4", "gpu_skin"),
    ("cpu_skin_lbs4", "cpu_skin"),
    ("peer_lbs4", "cpu_skin_lbs4"),
)

#: The issue's targets: key -> (comparison, bound). Ratio keys, plus ``pose_us``
#: (microseconds per character per frame) and ``scale.<case>.r2`` (linearity).
TARGETS: dict[str, tuple[str, float]] = {
    "gpu_skin/floor": ("<=", 1.5),
    "cpu_skin_upload/floor": ("<=", 2.5),
    "frame_gpu/frame_static": ("<=", 1.15),
    "frame_view/frame_naive": ("<=", 0.25),
    "peer_lbs/gpu_skin": (">=", 5.0),
    "cpu_skin_upload/gpu_skin": (">", 1.0),
    "pose_us": ("<=", 25.0),
    "scale.gpu_skin.r2": (">=", 0.99),
    "scale.cpu_skin.r2": (">=", 0.99),
    "gpu_skin/gpu_copy": ("<=", 1.2),
    "gpu_skin_lbs4/gpu_copy": ("<=", 1.5),
    "peer_lbs4/cpu_skin_lbs4": (">=", 3.0),
}

DEFAULT_ORDER = tuple(CASES)


def collector_for(quick: bool) -> Collector:
    """The collector settings of ``gpuskin bench`` (``--quick``: fewer, shorter samples)."""
    if quick:
        return Collector(warmup=1, repeat=7, min_repeat=3, budget_s=0.4)
    return Collector(warmup=3, repeat=41, min_repeat=11, budget_s=3.0)


def _compare(value: float, op: str, bound: float) -> bool:
    return {"<=": value <= bound, ">=": value >= bound, ">": value > bound,
            "<": value < bound}[op]


def linear_fit(x: Sequence[float], y: Sequence[float]) -> dict[str, float]:
    """Least-squares ``y = intercept + slope * x``, its R², and the largest relative
    residual |y - fit| / y over the points with at least a tenth of the largest x
    (below that a fixed per-call cost of microseconds dominates any relative measure)."""
    xa = np.asarray(x, dtype=np.float64)
    ya = np.asarray(y, dtype=np.float64)
    if xa.size < 2 or np.ptp(xa) == 0:
        raise ValueError("x: need at least two distinct points")
    slope, intercept = np.polyfit(xa, ya, 1)
    fit = intercept + slope * xa
    ss_res = float(np.sum((ya - fit) ** 2))
    ss_tot = float(np.sum((ya - ya.mean()) ** 2))
    r2 = 1.0 - ss_res / ss_tot if ss_tot > 0 else 1.0
    big = xa >= 0.1 * xa.max()
    rel = float(np.max(np.abs(ya - fit)[big] / np.maximum(np.abs(ya[big]), 1e-12)))
    return {"slope": float(slope), "intercept": float(intercept), "r2": r2,
            "max_rel_residual": rel}


def scale_summary(results: dict[str, Result]) -> dict[str, Any]:
    """Per skinning path: the points (vertices, ms), the slope in ms per million
    vertices, the intercept, R² and the worst relative residual of the linear fit."""
    out: dict[str, Any] = {}
    for path in ("gpu_skin", "cpu_skin", "floor"):
        pts: list[dict[str, Any]] = []
        for name, r in results.items():
            prefix = f"scale.{path}."
            if name.startswith(prefix):
                pts.append({
                    "label": name[len(prefix):],
                    "triangles": r.extra.get("skinned_triangles"),
                    "vertices": r.extra.get("skinned_vertices", r.extra.get("vertices")),
                    "median_ms": r.median_ms,
                    "min_ms": r.min_ms,
                    "max_ms": r.max_ms,
                    "iqr_ms": r.iqr_ms,
                })
        if not pts:
            continue
        pts.sort(key=lambda p: p["vertices"])
        entry: dict[str, Any] = {"points": pts}
        for p in pts:
            p["ms_per_mvert"] = p["median_ms"] / (p["vertices"] / 1e6)
        if len({p["vertices"] for p in pts}) >= 2:
            fit = linear_fit([p["vertices"] / 1e6 for p in pts], [p["median_ms"] for p in pts])
            entry.update(slope_ms_per_mvert=fit["slope"], intercept_ms=fit["intercept"],
                         r2=fit["r2"], max_rel_residual=fit["max_rel_residual"])
        out[path] = entry
    return out


def ratio_pairs(results: dict[str, Result]) -> list[tuple[str, str]]:
    """:data:`RATIOS`, plus ``frame_view.<crowd>/frame_naive.<crowd>`` for the crowd run."""
    pairs = list(RATIOS)
    for name in results:
        if name.startswith("frame_view."):
            pairs.append((name, "frame_naive." + name[len("frame_view."):]))
    return pairs


def compute_ratios(results: dict[str, Result], scale: dict[str, Any] | None = None
                   ) -> dict[str, float]:
    """Every :data:`RATIOS` entry both of whose medians were measured; with ``scale``,
    also the ratios of the per-vertex slopes (``slope:gpu_skin/floor``...), which
    leave out the fixed per-frame cost that dominates small scenes."""
    out: dict[str, float] = {}
    for num, den in ratio_pairs(results):
        r = ratio(results, num, den)
        if r is not None:
            out[f"{num}/{den}"] = r
    slopes = {k: v["slope_ms_per_mvert"] for k, v in (scale or {}).items()
              if "slope_ms_per_mvert" in v}
    for num, den in (("gpu_skin", "floor"), ("cpu_skin", "floor"), ("cpu_skin", "gpu_skin")):
        if num in slopes and den in slopes and slopes[den] > 0:
            out[f"slope:{num}/{den}"] = slopes[num] / slopes[den]
    return out


def check_targets(ratios: dict[str, float], results: dict[str, Result],
                  scale: dict[str, Any]) -> dict[str, dict[str, Any]]:
    values: dict[str, float] = dict(ratios)
    if "pose" in results:
        values["pose_us"] = 1000.0 * results["pose"].median_ms
    for path in ("gpu_skin", "cpu_skin"):
        if "r2" in scale.get(path, {}):
            values[f"scale.{path}.r2"] = scale[path]["r2"]
    out = {}
    for key, (op, bound) in TARGETS.items():
        if key in values:
            v = values[key]
            out[key] = {"value": v, "target": f"{op} {bound:g}", "met": _compare(v, op, bound)}
    return out


def _gl_info(env: BenchEnv) -> dict[str, str] | None:
    from engine.formats.errors import GpuskinError

    try:
        env.ctx  # noqa: B018 - creates the context
    except GpuskinError as exc:
        log.warning("no GL context for the machine description: %s", exc)
        return None
    return env.gl_info()


def run(
    env: BenchEnv,
    cases: Sequence[str] | None = None,
    collector: Collector | None = None,
    *,
    interleave: bool = True,
) -> dict[str, Any]:
    """Run ``cases`` (default: all, in :data:`CASES` order) and return the report object:

    ``{"machine", "triangles", "vertices", "scene", "results", "ratios", "ratios_min",
    "scale", "targets", "quick", "elapsed_s"}``. ``ratios`` divide medians, the figures
    the targets are checked on; ``ratios_min`` divide the fastest samples.
    """
    names = list(cases) if cases else list(DEFAULT_ORDER)
    unknown = [n for n in names if n not in CASES]
    if unknown:
        raise ValueError(f"cases: unknown {', '.join(unknown)} (known: {', '.join(CASES)})")
    col = collector or collector_for(env.quick)
    load_start = machine_info()["load_average"]
    t0 = time.perf_counter()
    uses_scene = any(CASES[n].scene for n in names)
    facts: dict[str, Any] = scene_facts(env.scene) if uses_scene else {}
    # The cases whose ratios matter most live together in groups and are sampled in
    # alternation, so a change in the machine's load between cases cannot skew a ratio.
    groups: dict[str, list[str]] = {}
    if interleave:
        for n in names:
            group = CASES[n].group
            if group is not None:
                groups.setdefault(group, []).append(n)
    together = {n for members in groups.values() for n in members}
    for members in groups.values():
        gens = []
        try:
            items = []
            for name in members:
                log.info("case %s", name)
                gen = CASES[name].run(env)
                gens.append(gen)
                items += [(w.name, w.fn, w.per, w.extra) for w in next(gen)]
            col.measure_interleaved(items)
        finally:
            for gen in gens:
                gen.close()
    for name in names:
        if name in together:
            continue
        log.info("case %s", name)
        for batch in CASES[name].run(env):
            if interleave and len(batch) > 1:
                col.measure_interleaved([(w.name, w.fn, w.per, w.extra) for w in batch])
            else:
                for w in batch:
                    col.measure(w.name, w.fn, per=w.per, extra=w.extra)
    scale = scale_summary(col.results)
    ratios = compute_ratios(col.results, scale)
    report: dict[str, Any] = {
        # The renderer string belongs in every report, GL case or not.
        "machine": {**machine_info(env.gl_info() or _gl_info(env)),
                    "load_average": load_start},
        "triangles": facts.get("triangles"),
        "vertices": facts.get("vertices"),
        "scene": facts,
        "quick": env.quick,
        "results": col.to_json(),
        "ratios": ratios,
    }
    for name in col.results:
        if name in ("pose", "pose_table") or name.startswith("scale.pose."):
            report["results"][name]["median_us"] = 1000.0 * col.results[name].median_ms
    if scale:
        report["scale"] = scale
    # The same ratios from the fastest samples: on a busy machine the minimum is the
    # estimate least touched by other processes (timeit's advice); compare the two.
    report["ratios_min"] = {
        f"{num}/{den}": col.results[num].min_ms / col.results[den].min_ms
        for num, den in ratio_pairs(col.results)
        if num in col.results and den in col.results and col.results[den].min_ms > 0
    }
    report["targets"] = check_targets(ratios, col.results, scale)
    report["elapsed_s"] = time.perf_counter() - t0
    report["load_average_end"] = machine_info()["load_average"]
    return report


# -- the table ------------------------------------------------------------------------


def format_table(report: dict[str, Any]) -> str:
    """The human-readable form of :func:`run`'s report."""
    m = report["machine"]
    sc = report.get("scene") or {}
    title = f"gpuskin bench{' --quick' if report.get('quick') else ''}"
    if sc:
        title += (f": {sc['triangles']} triangles, {sc['vertices']} vertices "
                  f"({sc['skinned_vertices']} skinned, {sc['characters']} characters)")
    width = max([34] + [len(k) + 2 for k in report["results"]] +
                [len(k) + 2 for k in report.get("ratios", {})])
    lines = [
        title,
        f"machine: {m.get('cpu')}, {m.get('cores')} cores; {m.get('renderer', 'no GL context')}"
        + (f", Mesa {m['mesa']}" if m.get("mesa") else "")
        + f"; numpy {m.get('numpy')}; LP_NUM_THREADS={m.get('LP_NUM_THREADS') or 'unset'}"
        + (f"; load average {m['load_average'][0]:.2f}" if m.get("load_average") else ""),
        "",
        f"{'case':<{width}}{'median ms':>11}{'min':>10}{'max':>10}{'spread':>8}{'n':>5}",
    ]
    for name, r in report["results"].items():
        note = ""
        if "median_us" in r:
            note = f"  ({r['median_us']:.1f} us per character)"
        lines.append(
            f"{name:<{width}}{format_ms(r['median_ms']):>11}{format_ms(r['min_ms']):>10}"
            f"{format_ms(r['max_ms']):>10}"
            f"{100 * r['spread']:>7.0f}%{r['repeats']:>5}{note}"
        )
    if report.get("scale"):
        lines += ["", f"{'scale (linear fit)':<{width}}{'ms / M vertices':>16}{'R^2':>8}"
                      f"{'worst residual':>16}"]
        for path, s in report["scale"].items():
            if "slope_ms_per_mvert" in s:
                lines.append(f"{path:<{width}}{s['slope_ms_per_mvert']:>16.2f}{s['r2']:>8.4f}"
                             f"{100 * s['max_rel_residual']:>15.1f}%")
    if report["ratios"]:
        lines += ["", f"{'ratio (same run)':<{width}}{'medians':>9}{'mins':>9}{'target':>10}"]
        targets = report.get("targets", {})
        mins = report.get("ratios_min", {})
        for key, v in report["ratios"].items():
            t = targets.get(key)
            mark = "" if t is None else f"{t['target']:>10}  {'met' if t['met'] else 'MISSED'}"
            m = f"{mins[key]:>9.2f}" if key in mins else " " * 9
            lines.append(f"{key:<{width}}{v:>9.2f}{m}{mark}")
        for key in ("pose_us", "scale.gpu_skin.r2", "scale.cpu_skin.r2"):
            t = targets.get(key)
            if t:
                lines.append(f"{key:<{width}}{t['value']:>9.3f}{'':>9}{t['target']:>10}  "
                             f"{'met' if t['met'] else 'MISSED'}")
    errs = {k: r["max_error_vs_cpu"] for k, r in report["results"].items()
            if "max_error_vs_cpu" in r}
    if errs:
        worst = max(errs, key=lambda k: errs[k])
        lines.append(f"\nchecked before timing: every GPU output matches the numpy path to "
                     f"{errs[worst]:.1e} of the scene's extent (worst: {worst})")
    lines.append(f"\n{report['elapsed_s']:.1f} s")
    return "\n".join(lines)
