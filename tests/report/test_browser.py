"""The HTML report in a real headless Chromium: it loads offline, without errors, with every image.

Skipped (never passed) where no Chromium is installed: ``apt-get install -y chromium`` (Debian) or
CI's ``.ci/run`` installs it.
"""

from __future__ import annotations

import json

import pytest

from tests.report.cdp import DevToolsPipe, find_browser

PAGE_FACTS = """JSON.stringify({
  title: document.title,
  images: Array.from(document.images).map(i => ({src: i.getAttribute('src'), complete: i.complete,
                                                   width: i.naturalWidth, height: i.naturalHeight})),
  tables: Array.from(document.querySelectorAll('table[id]')).map(t => t.id),
  summaryRows: document.querySelectorAll('#summary tbody tr').length,
  scripts: document.scripts.length
})"""


def test_report_renders_in_headless_chromium(request, tmp_path):
    browser = find_browser()
    if browser is None:
        pytest.skip("chromium not installed: no chromium, chromium-browser or google-chrome on PATH"
                    " (apt-get install -y chromium)")
    _, files = request.getfixturevalue("rendered")  # only now: a skip costs no rendering
    with DevToolsPipe(browser, str(tmp_path / "profile")) as chrome:
        target = chrome.send("Target.createTarget", {"url": "about:blank"})["targetId"]
        session = chrome.send("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
        for domain in ("Runtime", "Log", "Page", "Network"):
            chrome.send(f"{domain}.enable", session=session)
        chrome.send("Page.navigate", {"url": files.index_html.as_uri()}, session=session)
        chrome.wait_for("Page.loadEventFired", timeout=60)
        facts = json.loads(chrome.send("Runtime.evaluate", {"expression": PAGE_FACTS, "returnByValue": True},
                                       session=session)["result"]["value"])
        events = list(chrome.events)

    console_errors = [e["params"] for e in events if e.get("method") == "Runtime.consoleAPICalled"
                      and e["params"].get("type") in ("error", "assert")]
    exceptions = [e["params"] for e in events if e.get("method") == "Runtime.exceptionThrown"]
    log_errors = [e["params"]["entry"] for e in events if e.get("method") == "Log.entryAdded"
                  and e["params"]["entry"].get("level") == "error"]
    failed_loads = [e["params"] for e in events if e.get("method") == "Network.loadingFailed"]
    # offline: every request the page makes is for a local file
    requests = [e["params"]["request"]["url"] for e in events
                if e.get("method") == "Network.requestWillBeSent"]
    assert not console_errors and not exceptions and not log_errors and not failed_loads, (
        console_errors, exceptions, log_errors, failed_loads)
    assert requests and all(url.startswith("file://") for url in requests), requests

    assert facts["title"] == "soarbench test report"
    assert facts["scripts"] == 0
    assert len(facts["images"]) == len(files.figures) > 0
    broken = [image for image in facts["images"] if not (image["complete"] and image["width"] > 0)]
    assert not broken, broken
    for table_id in ("summary", "paper-t2", "paper-t3", "paper-t4", "paper-t5", "paper-t6"):
        assert table_id in facts["tables"]
    assert facts["summaryRows"] > 0


# Every element whose box pokes out of its parent's box (by more than a pixel) at the window's width.
OVERFLOWS = """JSON.stringify((() => {
  const out = [];
  for (const el of document.body.querySelectorAll('*')) {
    const parent = el.parentElement;
    if (!parent || parent === document.documentElement) continue;
    const box = el.getBoundingClientRect(), outer = parent.getBoundingClientRect();
    if (box.width === 0 && box.height === 0) continue;
    if (box.right > outer.right + 1 || box.left < outer.left - 1) {
      out.push({tag: el.tagName, id: el.id || (el.closest('[id]') || {}).id || '', right: box.right,
                parentRight: outer.right, parentTag: parent.tagName});
    }
  }
  return {overflows: out.slice(0, 20), count: out.length,
          pageWidth: document.documentElement.scrollWidth, windowWidth: window.innerWidth};
})())"""

WIDTH = 1400


def test_nothing_overflows_at_1400_px(request, tmp_path):
    """At a 1400 px window no element overflows its container and the page needs no sideways scroll;
    the screenshot is taken at that width (kept in tmp_path for a look)."""
    import base64
    import struct

    browser = find_browser()
    if browser is None:
        pytest.skip("chromium not installed (apt-get install -y chromium)")
    _, files = request.getfixturevalue("rendered")
    with DevToolsPipe(browser, str(tmp_path / "profile")) as chrome:
        target = chrome.send("Target.createTarget", {"url": "about:blank"})["targetId"]
        session = chrome.send("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
        chrome.send("Page.enable", session=session)
        chrome.send("Emulation.setDeviceMetricsOverride", {"width": WIDTH, "height": 900, "deviceScaleFactor": 1,
                                                           "mobile": False}, session=session)
        chrome.send("Page.navigate", {"url": files.index_html.as_uri()}, session=session)
        chrome.wait_for("Page.loadEventFired", timeout=60)
        facts = json.loads(chrome.send("Runtime.evaluate", {"expression": OVERFLOWS, "returnByValue": True},
                                       session=session)["result"]["value"])
        shot = base64.b64decode(chrome.send("Page.captureScreenshot", {"format": "png"}, session=session)["data"])
    (tmp_path / "report-1400px.png").write_bytes(shot)
    width, _height = struct.unpack(">II", shot[16:24])  # the PNG's IHDR
    assert width == WIDTH
    assert facts["windowWidth"] == WIDTH
    assert facts["count"] == 0, facts["overflows"]
    assert facts["pageWidth"] <= WIDTH, facts
