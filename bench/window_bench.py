"""The shared driver of the real-window benchmark scripts in this folder
(``realtime.py``, ``draw_less.py``, ``frame_parts.py``)."""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

from engine.benchmarks.collector import machine_info


def run_window_bench(name: str, measure: Callable[[Any, str, int], dict],
                     table: Callable[[str, dict], str], *, rounds: int, crowd: int,
                     json_out: str | None, skip_crowd: bool = False) -> int:
    """The shared driver of the real-window scripts in ``bench/``: the demo, then a
    crowd of ``crowd`` characters (half the rounds, at least 5), each printed as
    ``table`` makes it, with the load average at both ends; ``json_out`` gets the
    whole report. ``measure(scene, label, rounds)`` measures one scene.

    Returns the exit status (2 with a message when there is no display).
    """
    import json

    from engine.demo import build_demo
    from engine.demo.crowd import build_crowd
    from engine.outputs import write_text
    from engine.viewer import display_available

    if not display_available():
        print(f"{name}: needs a display (try xvfb-run)", file=sys.stderr)
        return 2
    report: dict[str, Any] = {"machine": machine_info(), "size": [1280, 720]}
    report["demo"] = measure(build_demo(), "demo", rounds)
    print(table("demo", report["demo"]), flush=True)
    if not skip_crowd:
        key = f"crowd{crowd}"
        report[key] = measure(build_crowd(crowd), f"crowd {crowd}", max(5, rounds // 2))
        print(table(f"crowd {crowd}", report[key]))
    report["load_average_end"] = machine_info()["load_average"]
    print(f"load average: {report['machine']['load_average']} at the start, "
          f"{report['load_average_end']} at the end")
    if json_out:
        write_text(json_out, json.dumps(report, indent=2, default=str) + "\n")
    return 0
