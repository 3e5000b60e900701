"""The trace viewer and the suite report in a real browser (headless Chromium): the pages load
from disk with no JavaScript console error, the panels render what the trace holds, scrubbing
to a time colours every node with its status at that time, the failure links and decision
markers move the scrubber, a truncated trace says so, a 120-node, 25,000-tick trace renders
within 2 s, and the suite report links each trial to its viewer. Each page's screenshot is written under the test's temp folder."""

from __future__ import annotations

import json

import pytest

from arch_bt.engine import read_trace
from arch_bt.suite.report import build_report, write_report
from arch_bt.viewer import write_viewer
from arch_bt.viewer.synthetic import write_synthetic_trace
from tests.browser import console_errors, open_page, start_browser
from tests.test_engine_trace import trace_file  # noqa: F401 - the fixture: a fake episode
from tests.test_suite_report_html import suite_out  # noqa: F401 - the fixture: a suite folder
from tests.test_suite_runner import suite

pytestmark = pytest.mark.timeout(120)


@pytest.fixture(scope="module")
def browser():
    driver = start_browser()
    yield driver
    driver.quit()


def css(driver, selector):
    from selenium.webdriver.common.by import By

    return driver.find_elements(By.CSS_SELECTOR, selector)


def expected_status(trace, node: int, t: float) -> str:
    """A node's status at ``t``, straight from the trace's status lines."""
    status = "INVALID"
    for r in trace.of_type("status"):
        if r["node"] == node and r["t"] <= t + 1e-9:
            status = r["to"]
    return status


def scrub_to(driver, t: float) -> None:
    """Move the scrubber as a user does: set the range input and fire its input event."""
    driver.execute_script("const s = document.getElementById('scrub'); s.value = arguments[0];"
                          "s.dispatchEvent(new Event('input'));", t)


def test_the_viewer_renders_tree_timeline_and_decisions(browser, trace_file, tmp_path):  # noqa: F811
    trace = read_trace(trace_file)
    page = write_viewer(trace_file, tmp_path / "trial.html")
    open_page(browser, page, tmp_path / "trial.png")
    assert len(css(browser, "#tree g.node")) == len(trace.header["nodes"])
    assert len(css(browser, "#gantt rect.bar")) == len(trace.of_type("primitive_start"))
    assert len(css(browser, "#gantt rect.bar.o-failure")) == 1
    assert len(css(browser, "#gantt .dmark")) == len(trace.of_type("decision"))
    first = trace.of_type("decision")[0]
    rows = css(browser, "#options tr[data-option]")
    assert [r.get_attribute("data-option") for r in rows] == [o["key"] for o in first["options"]]
    assert css(browser, "#options tr.chosen")[0].get_attribute("data-option") == first["choice"]
    assert len(css(browser, "#plots svg.plot")) == 4  # height, gripper, force, distance
    assert "jam" in css(browser, "#failtable")[0].text
    assert css(browser, "#banner")[0].is_displayed() is False
    assert (tmp_path / "trial.png").stat().st_size > 10_000


def test_scrubbing_shows_every_node_s_status_at_that_time(browser, trace_file, tmp_path):  # noqa: F811
    trace = read_trace(trace_file)
    page = write_viewer(trace_file, tmp_path / "trial.html")
    open_page(browser, page, tmp_path / "start.png")
    ends = sorted({r["t"] for r in trace.of_type("primitive_end")})
    times = [0.0] + [(a + b) / 2 for a, b in zip(ends, ends[1:])] + ends[:3]
    for t in times:
        scrub_to(browser, t)
        shown = {int(g.get_attribute("data-id")): g.get_attribute("data-status")
                 for g in css(browser, "#tree g.node")}
        assert shown == {n["id"]: expected_status(trace, n["id"], t)
                         for n in trace.header["nodes"]}, f"at t = {t}"
        decision = [d for d in trace.of_type("decision") if d["t"] <= t][-1]
        assert css(browser, "#options tr.chosen")[0].get_attribute("data-option") \
            == decision["choice"]
    assert not console_errors(browser)
    browser.save_screenshot(str(tmp_path / "scrubbed.png"))


def test_failure_links_and_decision_markers_move_the_scrubber(browser, trace_file, tmp_path):  # noqa: F811
    trace = read_trace(trace_file)
    page = write_viewer(trace_file, tmp_path / "trial.html")
    open_page(browser, page, tmp_path / "trial.png")
    fail = next(r for r in trace.of_type("primitive_end") if r["outcome"] == "failure")
    css(browser, "#failtable a.jump")[0].click()
    assert float(browser.execute_script("return archViewer.time()")) == pytest.approx(fail["t"])
    assert float(css(browser, "#scrub")[0].get_attribute("value")) == pytest.approx(fail["t"])
    failed = css(browser, f'#tree g.node[data-id="{fail["node"]}"]')[0]
    # it failed at this tick (and the arbiter restarted it in the same tick): marked as such
    assert failed.get_attribute("data-failed-now") == "1"
    assert failed.get_attribute("data-status") == expected_status(trace, fail["node"], fail["t"])
    last = trace.of_type("decision")[-1]
    # the timeline redraws itself after a resize (debounced), so the marker is looked up and
    # clicked in one step: a handle held across steps may belong to a replaced drawing
    browser.execute_script("const marks = document.querySelectorAll('#gantt .dmark');"
                           "marks[marks.length - 1].dispatchEvent("
                           "new MouseEvent('click', {bubbles: true}))")
    assert float(browser.execute_script("return archViewer.time()")) == pytest.approx(last["t"])
    # the keyboard steps from event to event
    browser.execute_script("archViewer.setTime(0)")
    css(browser, "body")[0].send_keys("\ue014")  # ArrowRight
    assert 0 < float(browser.execute_script("return archViewer.time()")) <= trace.result["t"]
    assert not console_errors(browser)


def test_a_truncated_trace_says_it_is_incomplete(browser, trace_file, tmp_path):  # noqa: F811
    text = trace_file.read_text()
    start = text.index('"type":"primitive_start"', len(text) // 2)
    cut = tmp_path / "cut.jsonl"
    cut.write_text(text[: text.index("\n", start) + 20])  # mid-line, while a primitive runs
    page = write_viewer(cut, tmp_path / "cut.html")
    open_page(browser, page, tmp_path / "cut.png")
    banner = css(browser, "#banner")[0]
    assert banner.is_displayed() and "Incomplete trace" in banner.text
    assert "no result line" in banner.text and "partial last line" in banner.text
    assert css(browser, "#result-badge")[0].text == "INCOMPLETE"
    assert len(css(browser, "#gantt rect.bar.o-open")) == 1


def test_a_120_node_25000_tick_trace_renders_within_2_s_and_scrubs_fast(browser, tmp_path):
    trace = write_synthetic_trace(tmp_path / "big.jsonl", n_nodes=120, ticks=25_000)
    page = write_viewer(trace, tmp_path / "big.html")
    assert page.stat().st_size < 5_000_000
    wall = open_page(browser, page, tmp_path / "big.png", ready="body[data-paint-ms]")
    paint_ms = float(css(browser, "body")[0].get_attribute("data-paint-ms"))
    assert paint_ms <= 2000 and wall <= 2.5, (paint_ms, wall)
    costs = browser.execute_script(
        "const out = []; for (const t of [12.3, 57.9, 101.1, 150.0, 199.0]) {"
        " const t0 = performance.now(); archViewer.setTime(t); out.push(performance.now() - t0); }"
        " return out;")
    assert sorted(costs)[len(costs) // 2] < 50 and max(costs) < 250, costs  # ms a step: smooth
    assert len(css(browser, "#gantt rect.bar")) > 300
    assert not console_errors(browser)
    (tmp_path / "big_timing.json").write_text(json.dumps({"paint_ms": paint_ms, "wall_s": wall,
                                                          "scrub_ms": costs}))


def test_the_suite_report_opens_each_trial_s_viewer(browser, suite_out, tmp_path):  # noqa: F811
    out, recs = suite_out
    rep = build_report(suite(trials=3), recs, ["leg_1", "leg_2"], out=out)
    paths = write_report(out, rep)
    open_page(browser, paths["html"], tmp_path / "report.png", ready="#trials")
    assert len(css(browser, "#trials tr[data-trial]")) == 3
    assert len(css(browser, "#failure-chart rect.seg")) == 2  # INSERT:jam, episode:error
    link = css(browser, "#trials tr[data-trial='1'] a")[0]
    assert link.text == "view"
    link.click()
    open_page(browser, out / rep["trial_table"][1]["viewer"], tmp_path / "trial_1.png")
    assert len(css(browser, "#gantt rect.bar.o-failure")) == 1
    assert not console_errors(browser)
