"""The demo job: map, estimation and accuracy figures on the shipped recordings."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from importlib import resources
from pathlib import Path
from typing import Any

from highrate.errors import UserError

DEMO_RIG = "dropbear-ds8"
RECORDINGS = ("steps10_test0.txt.gz", "randdwell_set0_test0.txt.gz")
ATTRIBUTION = (
    "Data: DROPBEAR Dataset-8 (A. Vereen, A. Downey, J. Dodson, A. G. Moura, "
    "High-Rate-SHM Working Group, 2023), CC BY-SA 4.0."
)


def shipped_recording(name: str) -> Path:
    """Path of a recording shipped in ``highrate/data/dropbear-ds8``."""
    path = resources.files("highrate") / "data" / "dropbear-ds8" / name
    if not path.is_file():
        raise UserError(f"shipped recording {name} is missing from the installation")
    return Path(str(path))


#: Seconds between the lines that say a long step is still running.
HEARTBEAT_S = 10.0


@contextmanager
def still_running(say: Callable[[str], None], what: str,
                  every_s: float = HEARTBEAT_S) -> Iterator[None]:
    """Say "`what`: still running (N s)" every `every_s` seconds until the block ends, so a
    first run that compiles the kernels is never silent (a warm run ends before the first
    line)."""
    done = threading.Event()
    started = time.perf_counter()

    def beat() -> None:
        while not done.wait(every_s):
            say(f"  {what}: still running ({time.perf_counter() - started:.0f} s)")

    thread = threading.Thread(target=beat, name="demo-heartbeat", daemon=True)
    thread.start()
    try:
        yield
    finally:
        done.set()
        thread.join()


def run_demo(out_dir: str | Path, echo: Callable[[str], None] | None = print) -> dict[str, Any]:
    """Run the demo into `out_dir`; return the summary (also written as summary.json/.txt).

    Written with the Python front door (`highrate.api`), as a user's script would be.
    """
    from highrate.api import estimate_file, load_rig
    from highrate.plots import plot_position_map
    from highrate_common.files import write_text_atomically
    from maps import save_map

    say = echo or (lambda _line: None)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise UserError(f"{out}: exists and is not a folder; give --out a folder")
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    rig = load_rig(DEMO_RIG)
    position_map = rig.position_map(count=301)
    map_path = save_map(position_map, out / f"{DEMO_RIG}-map.h5")
    map_png = plot_position_map(
        position_map,
        out / f"{DEMO_RIG}-map.png",
        title=f"{DEMO_RIG}: first mode vs roller position",
    )
    say(
        f"map: {map_path} and {map_png} ({position_map.pin_position_m.size} positions, "
        f"{position_map.frequency_range_hz[0]:.2f}-{position_map.frequency_range_hz[1]:.2f} Hz)"
    )
    say("estimating (the first run after an install compiles the numba kernels: about a "
        "minute, once; later runs take seconds) ...")
    runs = []
    table: list[str] = []
    for name in RECORDINGS:
        data = shipped_recording(name)
        stem = name.split(".")[0]
        for method in (None, "rls"):
            label = method or "default"
            written = {"out": str(out / f"{stem}-{label}.h5") if method is None else None,
                       "plot": str(out / f"{stem}-{label}.png") if method is None else None}
            with still_running(say, f"{stem}, {label} method"):
                result = estimate_file(data, rig, method=method, **written)
            summary = {**result.summary(), **written}
            runs.append(
                {
                    "recording": stem,
                    **{
                        k: summary[k]
                        for k in (
                            "method",
                            "samples",
                            "us_per_sample",
                            "final_frequency_hz",
                            "final_position_m",
                            "out",
                            "plot",
                        )
                    },
                    "accuracy": summary.get("accuracy"),
                    "tracking": summary.get("tracking"),
                }
            )
            line = _accuracy_line(stem, summary)
            table.append(line)
            say(line)
    result = {
        "rig": DEMO_RIG,
        "out": str(out),
        "map": str(map_path),
        "runs": runs,
        "wall_s": time.perf_counter() - started,
        "attribution": ATTRIBUTION,
    }
    say(WHY_BOTH)
    write_text_atomically(out / "summary.json", json.dumps(result, indent=2, default=str) + "\n")
    lines = [f"highrate demo ({result['wall_s']:.1f} s): rig {DEMO_RIG}", ATTRIBUTION, "",
             f"map: {map_path} ({position_map.pin_position_m.size} positions)", "",
             "Accuracy against the per-dwell FFT references (median and p90 over dwells of the "
             "per-dwell median relative error, from 100 ms after each dwell start; settle: "
             "median time to stay within 1 %):", *table, WHY_BOTH, "",
             "Files: " + ", ".join(sorted(p.name for p in out.iterdir() if p.is_file()))]
    write_text_atomically(out / "summary.txt", "\n".join(lines) + "\n")
    say(f"plots, result files and summary in {out.resolve()}/  ({result['wall_s']:.1f} s)")
    say(ATTRIBUTION)
    return result


#: Why the two methods agree, and why the default is still the paper's estimator.
WHY_BOTH = ("cl (the paper's MRAS + concurrent learning, the default) and rls (the baseline) "
            "fit the same forgetting memory on the same chain, so their figures agree; cl's gain "
            "makes it follow that fit without lag (docs/validation.md, \"Concurrent learning "
            "against RLS\")")


def _accuracy_line(stem: str, summary: dict) -> str:
    """One row of the demo's accuracy table (terminal and summary.txt)."""
    acc = summary.get("accuracy") or {}
    settle = acc.get("median_settle_s")
    settle_text = "-" if settle is None or settle != settle else f"{1e3 * settle:.0f} ms"
    return (
        f"{stem:22s} {summary['method']:10s} dwell frequency error: median "
        f"{100 * acc.get('median_error', 0):.3f} %  "
        f"p90 {100 * acc.get('p90_error', 0):.3f} %  settle {settle_text}  never settled "
        f"{acc.get('never_settled', '-')}  position RMSE "
        f"{1e3 * (summary.get('tracking') or {}).get('rmse_m', float('nan')):.2f} mm  "
        f"({summary['us_per_sample']:.2f} us/sample)"
    )
