"""First render of the trace viewer in headless Chromium, for a 120-node tree and a
25,000-tick trace (target: <= 2 s, page < 5 MB), and the cost of one scrub step.

The trace is synthetic (``arch_bt.viewer.synthetic``: decisions, failures, 1 Hz snapshots and
12.5 Hz state lines, like a 200 s trial). Each of ``--repeat`` fresh page loads reports the
page's own clock (``performance.now()`` from navigation start) when its first frame after the
initial draw is painted, and the wall time selenium's ``get`` took.

    .venv/bin/python bench/viewer_render.py [--out results/viewer/render.json]
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from arch_bt.engine import read_trace  # noqa: E402
from arch_bt.viewer import build_model, render_html  # noqa: E402
from arch_bt.viewer.synthetic import write_synthetic_trace  # noqa: E402
from tests.browser import start_browser  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, default=120)
    ap.add_argument("--ticks", type=int, default=25_000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--out", type=Path, default=None, help="write the numbers as JSON")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        trace_path = write_synthetic_trace(Path(tmp) / "big.jsonl", args.nodes, args.ticks)
        trace_bytes = trace_path.stat().st_size
        t0 = time.perf_counter()
        trace = read_trace(trace_path)
        t1 = time.perf_counter()
        page = render_html(build_model(trace, trace_path))
        t2 = time.perf_counter()
        html_path = Path(tmp) / "big.html"
        html_path.write_text(page, encoding="utf-8")
        driver = start_browser()
        paint, wall, scrub = [], [], []
        try:
            for _ in range(args.repeat):
                w0 = time.perf_counter()
                driver.get(html_path.as_uri())
                while not driver.execute_script("return document.body.dataset.paintMs"):
                    time.sleep(0.01)
                wall.append(time.perf_counter() - w0)
                paint.append(float(driver.execute_script("return document.body.dataset.paintMs")))
                scrub += driver.execute_script(
                    "const out = []; for (let k = 1; k < 40; k++) { const t0 = performance.now();"
                    " archViewer.setTime(k * 5.0); out.push(performance.now() - t0); } return out;")
                errors = [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]
                if errors:
                    raise SystemExit(f"console errors: {errors}")
        finally:
            driver.quit()
    res = {
        "nodes": args.nodes, "ticks": trace.result["ticks"], "trace_bytes": trace_bytes,
        "trace_lines": len(trace.records) + 1, "page_bytes": len(page.encode("utf-8")),
        "read_trace_s": round(t1 - t0, 3), "build_page_s": round(t2 - t1, 3),
        "first_paint_ms": {"median": statistics.median(paint), "max": max(paint), "all": paint},
        "load_wall_s": {"median": round(statistics.median(wall), 3), "max": round(max(wall), 3)},
        "scrub_step_ms": {"median": round(statistics.median(scrub), 2),
                          "max": round(max(scrub), 2)},
        "machine": {"platform": platform.platform(), "python": platform.python_version()},
    }
    text = json.dumps(res, indent=1)
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
