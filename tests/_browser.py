"""Headless Chromium for the tests that look at what a user sees: the browser (Playwright on
/usr/bin/chromium, never a download), pages that block requests, Run All in a JupyterLab page,
screenshots retried until WebGL has drawn, and the 2R's red tip counted in them."""

import contextlib
from pathlib import Path

import numpy as np
from PIL import Image

CHROMIUM = Path("/usr/bin/chromium")
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--enable-unsafe-swiftshader"]
SHOTS = Path(__file__).resolve().parents[1] / "build" / "screenshots"
MISSING = ("headless browser tests need /usr/bin/chromium (apt-get install chromium; "
           ".ci/run installs it)")


@contextlib.contextmanager
def chromium(profile, viewport):
    """A Chromium context on a fresh ``profile`` folder with a ``viewport`` {"width", "height"}."""
    from playwright.sync_api import sync_playwright

    SHOTS.mkdir(parents=True, exist_ok=True)
    with sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(str(profile), executable_path=str(CHROMIUM), args=ARGS,
                                                   headless=True, viewport=viewport)
        ctx.set_default_timeout(60_000)
        try:
            yield ctx
        finally:
            ctx.close()


def blocking_page(context, allowed):
    """A page whose requests outside ``allowed`` (URL prefixes) are blocked and listed in ``page.blocked``."""
    page = context.new_page()
    page.blocked = []

    def route(r):
        if r.request.url.startswith(allowed):
            r.continue_()
        else:
            page.blocked.append(r.request.url)
            r.abort()

    page.route("**/*", route)
    return page


def notebook(sources):
    """An nbformat-4 notebook (a dict) of code cells ``sources``, python3 kernel, no outputs."""
    cells = [{"cell_type": "code", "execution_count": None, "id": f"c{k}", "metadata": {}, "outputs": [],
              "source": src} for k, src in enumerate(sources)]
    return {"cells": cells, "nbformat": 4, "nbformat_minor": 5,
            "metadata": {"kernelspec": {"display_name": "Python 3 (ipykernel)", "language": "python",
                                        "name": "python3"}}}


def run_all(page, url, hide_left=False):
    """Open the notebook at ``url`` (a JupyterLab page started with ``expose_app_in_browser``) in
    ``page``, wait for its kernel, Run All, and wait until a cell printed "notebook done"."""
    page.goto(url)
    page.wait_for_function(
        "() => { const w = window.jupyterapp && window.jupyterapp.shell.currentWidget;"
        " const k = w && w.sessionContext && w.sessionContext.session && w.sessionContext.session.kernel;"
        " return k && k.status === 'idle'; }", timeout=120_000)
    if hide_left:
        page.evaluate("window.jupyterapp.commands.execute('application:toggle-left-area')")
    page.evaluate("window.jupyterapp.commands.execute('notebook:run-all-cells')")
    page.get_by_text("notebook done").wait_for(timeout=120_000)
    return page


def shoot_until(target, path, check, tries=5):
    """Screenshot ``target`` (a page or a locator) to ``path`` until ``check(path)`` holds, 1.5 s
    apart (WebGL's first frames may be blank); the last screenshot's path."""
    for _ in range(tries):
        getattr(target, "page", target).wait_for_timeout(1500)       # a locator's page, or the page
        target.screenshot(path=str(path))
        if check(path):
            break
    return path


def red_pixels(path):
    """Pixels of the 2R's red tip sphere (0xd62728) in a screenshot."""
    rgb = np.asarray(Image.open(path).convert("RGB"), dtype=int)
    return int(((rgb[..., 0] > 150) & (rgb[..., 1] < 90) & (rgb[..., 2] < 90)).sum())
