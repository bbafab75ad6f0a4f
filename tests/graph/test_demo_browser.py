"""The demo in a real browser (Debian's Chromium through Playwright): type a command, see the image.

Set ``CHATSTITCH_UPDATE_SCREENSHOT=1`` to also refresh ``docs/demo.png``.
"""

import os
import shutil
import socket
from pathlib import Path

import pytest

CHROMIUM = "/usr/bin/chromium"
ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
DOCS = Path(__file__).resolve().parents[2] / "docs" / "demo.png"

pytestmark = pytest.mark.skipif(
    not Path(CHROMIUM).exists(), reason=f"{CHROMIUM} is missing (apt-get install chromium)"
)


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def test_type_a_command_and_see_the_panorama(tmp_path):
    playwright_api = pytest.importorskip("playwright.sync_api", reason="pip install playwright")
    pytest.importorskip("gradio")
    from chatstitch.graph.demo import launch, make_demo

    os.environ.setdefault("GRADIO_ANALYTICS_ENABLED", "False")
    demo = make_demo(model="rules")
    port = free_port()
    launch(demo, "127.0.0.1", port, prevent_thread_lock=True, quiet=True)
    try:
        with playwright_api.sync_playwright() as play:
            context = play.chromium.launch_persistent_context(
                str(tmp_path / "profile"),
                executable_path=CHROMIUM,
                args=ARGS,
                headless=True,
                viewport={"width": 1500, "height": 1000},
            )
            try:
                page = context.new_page()
                page.goto(f"http://127.0.0.1:{port}/", wait_until="domcontentloaded", timeout=60_000)
                box = page.locator("#cs-input textarea")
                box.wait_for(timeout=60_000)
                assert page.locator("#cs-image img").count() == 0
                box.fill("Stitch the surround view from the sample street")
                box.press("Enter")
                image = page.locator("#cs-image img")
                image.wait_for(timeout=120_000)
                page.wait_for_function(
                    "() => { const i = document.querySelector('#cs-image img');"
                    " return i && i.complete && i.naturalWidth > 0; }",
                    timeout=60_000,
                )
                assert image.evaluate("i => i.naturalWidth") > 1000
                page.get_by_text("Stitched the street surround view").first.wait_for(timeout=60_000)
                assert page.get_by_text("Background Stitching").count() >= 1
                # a second round from an example button: the image changes again, the table fills
                first = image.get_attribute("src")
                page.get_by_role("button", name="load partners from samples/street/partners.json").click()
                page.wait_for_function(
                    "s => { const i = document.querySelector('#cs-image img');"
                    " return i && i.getAttribute('src') !== s && i.complete && i.naturalWidth > 0; }",
                    arg=first,
                    timeout=120_000,
                )
                page.wait_for_function(
                    "() => (document.querySelector('#cs-partners') || {}).textContent.includes('hatchback')",
                    timeout=60_000,
                )
                shot = tmp_path / "demo.png"
                page.screenshot(path=str(shot), full_page=True)
                assert shot.stat().st_size > 10_000
                if os.environ.get("CHATSTITCH_UPDATE_SCREENSHOT") == "1":
                    DOCS.parent.mkdir(parents=True, exist_ok=True)
                    shutil.copyfile(shot, DOCS)
            finally:
                context.close()
    finally:
        demo.close()
        demo.chatstitch_app.close()
