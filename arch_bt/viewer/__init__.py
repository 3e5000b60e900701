"""Inspecting execution: a trace as one self-contained HTML page (``arch trace view``), and a
live terminal view of a running trial (``arch trace follow``).

* :mod:`arch_bt.viewer.model`: trace -> compact JSON model (every count and series, once);
* :mod:`arch_bt.viewer.page`: the model embedded in the HTML/JS template;
* :mod:`arch_bt.viewer.follow`: re-reads a growing trace and redraws the terminal.

Pure Python and a template file: imports neither pybullet nor torch.
"""

from arch_bt.viewer.model import VIEWER_SCHEMA, ViewerModel, build_model
from arch_bt.viewer.page import render_html, write_viewer

__all__ = ["VIEWER_SCHEMA", "ViewerModel", "build_model", "render_html", "write_viewer"]
