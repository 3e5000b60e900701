"""The self-contained HTML page of a trace: the template (``templates/trace_viewer.html``, inline
CSS and vanilla JS, no network) with the viewer model embedded as JSON."""

from __future__ import annotations

import html
import json
import logging
import math
from importlib import resources
from pathlib import Path
from typing import Any

from arch_bt.engine.trace import read_trace
from arch_bt.viewer.model import ViewerModel, build_model

log = logging.getLogger(__name__)

_TEMPLATE = "trace_viewer.html"


def template() -> str:
    return resources.files("arch_bt.viewer").joinpath("templates", _TEMPLATE).read_text("utf-8")


def model_json(model: ViewerModel) -> str:
    """The model as JSON safe inside a ``<script>`` element: every ``<`` is escaped (``\\u003c``
    is the same string to JSON), so no text from a trace can close or open an element."""
    data = model.to_json()
    try:
        text = json.dumps(data, separators=(",", ":"), allow_nan=False, default=str)
    except ValueError:  # a NaN or infinity somewhere: JSON.parse takes neither
        text = json.dumps(_finite(data), separators=(",", ":"), allow_nan=False, default=str)
    return text.replace("<", "\\u003c")


def _finite(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_finite(x) for x in v]
    return v


def render_html(model: ViewerModel) -> str:
    info = model.info
    title = (f"{info.get('tree_name', 'trace')} · {info.get('task', '?')} · seed "
             f"{info.get('seed', '?')} — ARCH-BT trace")
    page = template()
    return page.replace("__TITLE__", html.escape(title)).replace("__MODEL__", model_json(model))


def write_viewer(trace_path: str | Path, out: str | Path, image: Path | None = None) -> Path:
    """Read ``trace_path`` and write its viewer page to ``out``; a :class:`TraceError` (an
    :class:`~arch_bt.errors.InputError`) for a file that is not a trace this version reads."""
    trace_path, out = Path(trace_path), Path(out)
    model = build_model(read_trace(trace_path), trace_path, image=image)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(render_html(model), encoding="utf-8")
    log.info("wrote %s (%d bytes)", out, out.stat().st_size)
    return out
