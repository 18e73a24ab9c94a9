"""Headless Chromium (Debian's ``chromium`` + ``chromium-driver``) driven by Selenium, for
the browser tests (test_explore.py, test_report_browser.py)."""

from __future__ import annotations

import shutil
import time

from selenium import webdriver
from selenium.webdriver.chrome.service import Service

#: JS: every element matching a CSS selector, through the shadow roots Bokeh 3 uses.
DEEP_QUERY = """
const sel = arguments[0], found = [];
const walk = (root) => {
  root.querySelectorAll(sel).forEach((e) => found.push(e));
  root.querySelectorAll('*').forEach((e) => { if (e.shadowRoot) walk(e.shadowRoot); });
};
walk(document);
"""


def chrome(proxy_dead: bool = False) -> webdriver.Chrome:
    """A headless Chromium with the console and DevTools network events logged.

    **Arguments:**

    - `proxy_dead`: route every request through a proxy on a closed port, so that any
      network request fails (the offline report test).
    """
    binary = shutil.which("chromium") or shutil.which("chromium-browser")
    driver = shutil.which("chromedriver")
    assert binary and driver, "install Debian's chromium and chromium-driver (make test does)"
    opts = webdriver.ChromeOptions()
    opts.binary_location = binary
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
              "--window-size=1200,1500", "--no-first-run", "--disable-extensions",
              "--disable-background-networking", "--disable-component-update"):
        opts.add_argument(a)
    if proxy_dead:
        opts.add_argument("--proxy-server=http://127.0.0.1:9")
        opts.add_argument("--proxy-bypass-list=<-loopback>")
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL", "performance": "ALL"})
    return webdriver.Chrome(service=Service(driver), options=opts)


def wait_for(fn, timeout: float = 60.0, what: str = "condition"):
    """Poll `fn` every 0.1 s until it returns a truthy value; return it (or fail)."""
    end = time.monotonic() + timeout
    last = None
    while time.monotonic() < end:
        try:
            last = fn()
        except Exception as exc:  # the page may still be building
            last = exc
        else:
            if last:
                return last
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what} (last: {last!r})")


def severe_console(entries) -> list[str]:
    """The console entries at error level."""
    return [e["message"] for e in entries if e.get("level") == "SEVERE"]
