"""Fixtures of the dashboard's tests: real stores written by the real CLI, the real server on a
loopback port, and a real headless browser (Debian's chromium and chromedriver, driven by
selenium; the browser tests skip where either is missing)."""

from __future__ import annotations

import contextlib
import re
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

pytest.importorskip("starlette", reason="evopolctl serve needs the extra evopolctl[serve]")

RUNS = Path(__file__).resolve().parents[2] / "runs"
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")


def experiment(folder: Path, n_iter: int, name: str = "function") -> Path:
    """Experiment 1 (runs/function.toml) with ``n_iter`` iterations: about 200 rollouts/s here."""
    path = folder / f"{name}-{n_iter}.toml"
    path.write_text((RUNS / "function.toml").read_text().replace("n_iter = 100", f"n_iter = {n_iter}")
                    .replace('name = "function"', f'name = "{name}"'))
    return path


def cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    proc = subprocess.run([sys.executable, "-m", "evopolctl.cli", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=600)
    assert proc.returncode == 0, f"{args}: exit {proc.returncode}\n{proc.stderr}"
    return proc


@contextlib.contextmanager
def serving(db: str, *args: str, cwd: Path | None = None) -> Iterator[tuple[str, list[str]]]:
    """``evopolctl serve --db DB --port 0 ARGS`` running: (its URL, the lines it printed before it)."""
    proc = subprocess.Popen([sys.executable, "-m", "evopolctl.cli", "serve", "--db", db, "--port", "0", *args],
                            stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True, cwd=cwd)
    lines: list[str] = []
    try:
        while not lines or not lines[-1].startswith("serving"):
            line = proc.stderr.readline()
            assert line, f"serve exited {proc.wait()} before serving: {''.join(lines)}"
            lines.append(line)
        yield re.search(r"(http://\S+?/)", lines[-1]).group(1), lines
    finally:
        proc.terminate()
        proc.wait(timeout=30)


@pytest.fixture
def browser(tmp_path):
    """A headless chromium whose console (every level) selenium can read."""
    webdriver = pytest.importorskip("selenium.webdriver")
    from selenium.webdriver.chrome.service import Service

    if CHROMIUM is None or CHROMEDRIVER is None:
        pytest.skip("no chromium or chromedriver (apt-get install chromium chromium-driver)")
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--no-first-run",
                "--disable-background-networking", "--disable-component-update", "--window-size=1400,1000",
                f"--user-data-dir={tmp_path / 'chromium'}"):
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    # the driver named explicitly: Selenium Manager never looks one up on the network
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    driver.set_page_load_timeout(60)
    yield driver
    driver.quit()


def console_errors(driver) -> list[dict]:
    """The browser console's errors since the last call (a failed request is one too)."""
    return [entry for entry in driver.get_log("browser") if entry["level"] == "SEVERE"]


@pytest.fixture(scope="module")
def function_store(tmp_path_factory) -> Path:
    """A store of three finished runs of experiment 1: 20, 30 and 20 iterations, the third tagged."""
    folder = tmp_path_factory.mktemp("function-store")
    db = folder / "store.db"
    for n_iter in (20, 30, 20):
        cli("learn", str(experiment(folder, n_iter)), "--db", str(db))
    cli("runs", "tag", "3", "lab=b", "--db", str(db))
    return db
