"""The dashboard in a real browser (Debian's Chromium, driven by Playwright) against a real
system."""

import shutil

import pytest
from playwright.sync_api import sync_playwright

pytestmark = pytest.mark.timeout(120)
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
# Without the background-networking switches Chromium keeps trying to reach Google's hosts.
CHROMIUM_ARGS = [
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def test_dashboard_shows_live_tracks_and_health(system_factory, tmp_path):
    system = system_factory()
    system.wait_for(
        lambda: len(system.tracks()) == 5 and len(system.health_pids()) == 6, 60, "a running demo"
    )
    errors: list[str] = []
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        page.on("pageerror", lambda error: errors.append(str(error)))
        page.goto(system.url + "/")
        page.wait_for_function(
            "document.querySelectorAll('#tracks tbody tr').length === 5", timeout=20_000
        )
        page.wait_for_function(
            "document.getElementById('floor').dataset.drawnTracks === '5'", timeout=10_000
        )
        page.wait_for_function(
            "document.querySelectorAll('#services li.ok').length === 6", timeout=15_000
        )
        assert page.text_content("#connection") == "live"
        assert page.input_value("#camera") == "cam0"
        first_frame = int(page.text_content("#latency").split()[1].rstrip(","))
        page.wait_for_timeout(500)
        assert int(page.text_content("#latency").split()[1].rstrip(",")) > first_frame, (
            "no new frames"
        )
        states = page.eval_on_selector_all(
            "#tracks tbody tr td:nth-child(3)", "cells => cells.map(c => c.textContent)"
        )
        assert states == ["confirmed"] * 5
        qualities = page.eval_on_selector_all(
            "#tracks tbody tr td:nth-child(9)", "cells => cells.map(c => c.textContent)"
        )
        assert len(qualities) == 5 and all(q for q in qualities), qualities
        # Trails: the robots move, so each has points from the last 5 s behind it.
        page.wait_for_function(
            "Number(document.getElementById('floor').dataset.trailPoints) > 10", timeout=10_000
        )
        # The camera preview: an MJPEG stream the browser decodes (the synthetic camera's size).
        page.wait_for_function(
            "document.getElementById('preview').naturalWidth > 0", timeout=20_000
        )
        assert page.eval_on_selector("#preview", "i => i.naturalWidth") == 640
        page.screenshot(path=str(tmp_path / "dashboard.png"))
        browser.close()
    assert not errors, errors


TOKEN = "dashboard-read-token"


def test_with_tokens_the_dashboard_opens_once_with_its_token(system_factory):
    """With tokens set the page itself needs one: /?token= sets the cookie (and leaves the address
    bar), then the page's fetches, its WebSocket and the preview's <img> carry it."""
    system = system_factory(gateway={"read_tokens": [TOKEN]})
    system.wait_for(
        lambda: len(system.health_pids()) == 6, 60, "a running demo"
    )  # /v1/health: open
    errors: list[str] = []
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        page.on("pageerror", lambda error: errors.append(str(error)))
        refused = page.goto(system.url + "/")
        assert refused is not None and refused.status == 401
        assert page.context.request.get(system.url + "/static/dashboard.js").status == 401
        opened = page.goto(system.url + f"/?token={TOKEN}")
        assert opened is not None and opened.status == 200
        assert page.url == system.url + "/"  # the token left the address bar
        page.wait_for_function(
            "document.querySelectorAll('#tracks tbody tr').length === 5", timeout=30_000
        )
        page.wait_for_function(
            "document.querySelectorAll('#services li.ok').length === 6", timeout=15_000
        )
        page.wait_for_function(
            "document.getElementById('preview').naturalWidth > 0", timeout=20_000
        )
        assert page.text_content("#connection") == "live"
        assert page.context.request.get(system.url + "/openapi.json").status == 200
        browser.close()
    assert not errors, errors


# Pixels of the preview's current frame near the ground-truth overlay's magenta (255, 0, 255),
# read back through a canvas (the stream is same-origin, so the canvas is not tainted).
MAGENTA_PIXELS = """image => {
  if (!image.naturalWidth) return -1;  // a new stream, no frame decoded yet
  const canvas = document.createElement("canvas");
  canvas.width = image.naturalWidth;
  canvas.height = image.naturalHeight;
  const context = canvas.getContext("2d");
  context.drawImage(image, 0, 0);
  const data = context.getImageData(0, 0, canvas.width, canvas.height).data;
  let count = 0;
  for (let i = 0; i < data.length; i += 4) {
    if (data[i] > 190 && data[i + 1] < 90 && data[i + 2] > 190) count += 1;
  }
  return count;
}"""


def test_ground_truth_toggle_draws_and_hides_the_overlay(system_factory):
    """A sim camera publishes its GroundTruthSet on fleetsight/<camera>/groundtruth; the toggle
    (shown for sim cameras only) asks the gateway's preview to draw it, and clicking again stops."""
    system = system_factory(
        cameras=[{"id": "cam0", "source": {"type": "sim", "arena": {"seed": 3}}}]
    )
    system.wait_for(
        lambda: {"camera", "gateway"} <= set(system.health_pids()), 60, "the camera and gateway up"
    )
    errors: list[str] = []
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        page.on("pageerror", lambda error: errors.append(str(error)))
        page.goto(system.url + "/")
        page.wait_for_function("!document.getElementById('truth-toggle').hidden", timeout=20_000)
        page.wait_for_function(
            "document.getElementById('preview').naturalWidth > 0", timeout=20_000
        )
        page.wait_for_timeout(1000)  # a few frames in
        without = page.eval_on_selector("#preview", MAGENTA_PIXELS)

        page.click("#truth-on")
        assert "truth=true" in page.eval_on_selector("#preview", "i => i.src")
        # Five robots' boxes (2 px outlines) and keypoints: hundreds of magenta pixels.
        page.wait_for_function(
            f"(({MAGENTA_PIXELS})(document.getElementById('preview'))) > {without + 300}",
            timeout=20_000,
        )
        shown = page.eval_on_selector("#preview", MAGENTA_PIXELS)

        page.click("#truth-on")
        assert "truth=" not in page.eval_on_selector("#preview", "i => i.src")
        page.wait_for_function(
            f"(n => n >= 0 && n <= {without + 50})"
            f"(({MAGENTA_PIXELS})(document.getElementById('preview')))",
            timeout=20_000,
        )
        hidden = page.eval_on_selector("#preview", MAGENTA_PIXELS)
        browser.close()
    assert not errors, errors
    assert shown > without + 300 and hidden <= without + 50, (without, shown, hidden)
