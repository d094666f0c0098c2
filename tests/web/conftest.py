"""Fixtures of the web tests: demo servers and a headless browser.

The browser is Debian's Chromium (``/usr/bin/chromium``, installed by
``scripts/system-deps.sh``) driven by Playwright; no browser is ever downloaded. Screenshots go
to the test's ``tmp_path`` and are copied to ``test-artifacts/`` at the repository root.
"""

from __future__ import annotations

import shutil
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from cobench.apps.web.demo import DemoOptions, DemoServer

CHROMIUM = Path("/usr/bin/chromium")
REPO = Path(__file__).resolve().parents[2]
ARTIFACTS = REPO / "test-artifacts"

DemoFactory = Callable[..., DemoServer]


def wait_until(condition: Callable[[], Any], what: str, timeout: float = 20.0) -> Any:
    """Poll ``condition`` until it returns something truthy (returned); fail after ``timeout``."""
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.02)


def _start_demo(folder: Path, servers: list[DemoServer], **overrides: Any) -> DemoServer:
    folder.mkdir(parents=True, exist_ok=True)
    library = folder / "skills"
    library.mkdir(exist_ok=True)
    options: dict[str, Any] = {
        "mode": "peer",
        "human": "remote",
        "seed": 0,
        "speed": 1.0,
        "port": 0,
        "rosbridge_port": 0,
        "database": folder / "demo.taskdb",
        "library": library,
        "task": None,
    }
    options.update(overrides)
    server = DemoServer(DemoOptions(**options)).start()
    servers.append(server)
    return server


@pytest.fixture
def start_demo(tmp_path: Path) -> Iterator[DemoFactory]:
    """Start a ``DemoServer`` (peer mode, remote human, free ports, files under ``tmp_path``;
    keyword arguments override ``DemoOptions``); every one started is stopped afterwards."""
    servers: list[DemoServer] = []
    count = iter(range(1_000_000))

    def start(**overrides: Any) -> DemoServer:
        return _start_demo(tmp_path / f"demo{next(count)}", servers, **overrides)

    yield start
    for server in reversed(servers):
        server.stop()


@pytest.fixture(scope="module")
def module_demo(tmp_path_factory: pytest.TempPathFactory) -> Iterator[DemoServer]:
    """One live demo (peer mode, remote human) shared by a module's read-only tests."""
    servers: list[DemoServer] = []
    server = _start_demo(tmp_path_factory.mktemp("demo"), servers)
    yield server
    server.stop()


# -- the browser ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    """Headless Debian Chromium under Playwright, one per test module (so Playwright's event
    loop is gone before other modules' asyncio tests run)."""
    from playwright import sync_api

    # the browser tests are part of `make test`: a missing browser is a failure, not a skip
    assert CHROMIUM.exists(), (
        f"{CHROMIUM} is missing: run `sudo bash scripts/system-deps.sh` (apt-get install chromium)"
    )
    with sync_api.sync_playwright() as playwright:
        chromium = playwright.chromium.launch(executable_path=str(CHROMIUM), headless=True)
        try:
            yield chromium
        finally:
            chromium.close()


@dataclass
class Tab:
    """A page in a fresh browser context, with every console error and uncaught exception."""

    page: Any
    context: Any
    errors: list[str] = field(default_factory=list)

    def screenshot(self, name: str, folder: Path) -> Path:
        """Save a full-page PNG as ``folder/name.png`` and copy it to ``test-artifacts/``."""
        path = folder / f"{name}.png"
        self.page.screenshot(path=str(path), full_page=True)
        ARTIFACTS.mkdir(exist_ok=True)
        shutil.copy(path, ARTIFACTS / path.name)
        return path


@pytest.fixture
def open_tab(browser: Any) -> Iterator[Callable[..., Tab]]:
    """``open_tab(url, touch=False)``: a page loaded at ``url`` in its own context (a touch
    screen when ``touch``), collecting console errors and page errors."""
    tabs: list[Tab] = []

    def open_(url: str, *, touch: bool = False, width: int = 1400, height: int = 900) -> Tab:
        context = browser.new_context(
            viewport={"width": width, "height": height}, has_touch=touch, is_mobile=False
        )
        page = context.new_page()
        tab = Tab(page, context)
        page.on(
            "console",
            lambda message: (
                tab.errors.append(f"console: {message.text}") if message.type == "error" else None
            ),
        )
        page.on("pageerror", lambda error: tab.errors.append(f"pageerror: {error}"))
        tabs.append(tab)
        page.goto(url, wait_until="load")
        return tab

    yield open_
    for tab in tabs:
        tab.context.close()
