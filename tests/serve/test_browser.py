"""The dashboard in a real headless browser (chromium, driven by selenium) while a real `learn`
writes to the store it reads: the runs page lists the run and its count of rollouts grows
without a reload, the run page draws its plots with no error in the console, and a filter
narrows the list."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest

pytest.importorskip("selenium", reason="the browser tests drive chromium through selenium (the test extra)")

from selenium.webdriver.common.by import By  # noqa: E402
from selenium.webdriver.support.ui import WebDriverWait  # noqa: E402

from evopolctl.limits import MAX_ITERATIONS  # noqa: E402

from .conftest import cli, console_errors, experiment, serving  # noqa: E402

# slow, and exclusive: they time the pages against the wall clock (within 2 s)
pytestmark = [pytest.mark.slow, pytest.mark.exclusive]


def watch(driver, script: str, seconds: float, learn: subprocess.Popen) -> list[tuple[float, object]]:
    """(time, value) each time ``script``'s value changed, sampled every 0.1 s for ``seconds``
    or until ``learn`` ends."""
    seen: list[tuple[float, object]] = []
    end = time.monotonic() + seconds
    while time.monotonic() < end and learn.poll() is None:
        value = driver.execute_script(script)
        if not seen or value != seen[-1][1]:
            seen.append((time.monotonic(), value))
        time.sleep(0.1)
    return seen


def longest_wait(changes: list[tuple[float, object]]) -> float:
    return max(b[0] - a[0] for a, b in zip(changes, changes[1:]))


def test_the_dashboard_follows_a_learn_as_it_writes(browser, tmp_path):
    db = str(tmp_path / "store.db")
    cli("learn", str(experiment(tmp_path, 20, "short")), "--db", db)  # run 1, finished before
    # run 2 learns until the test stops it: a fixed count ended too soon on a faster machine
    long_run = experiment(tmp_path, MAX_ITERATIONS, "long")
    with serving(db) as (url, _):
        browser.get(url)
        browser.execute_script("window.notReloaded = true")
        learn = subprocess.Popen([sys.executable, "-m", "evopolctl.cli", "learn", str(long_run), "--db", db],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                                 preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        try:
            cell = "const c = document.querySelector('tr[data-run=\"2\"] .n_rollouts'); return c && Number(c.textContent)"
            WebDriverWait(browser, 30, 0.1).until(lambda d: d.execute_script(cell))  # listed, with rollouts
            assert "live" in browser.find_element(By.CSS_SELECTOR, 'tr[data-run="2"]').text
            counts = watch(browser, cell, 6, learn)
            assert len(counts) >= 3 and [c for _, c in counts] == sorted(c for _, c in counts), counts
            assert longest_wait(counts) < 2.0, counts  # new rollouts shown within 2 s
            assert browser.execute_script("return window.notReloaded") is True

            browser.get(f"{url}runs/2")
            points = "const p = document.getElementById('plot-reward'); return p.data ? p.data[0].x.length : 0"
            WebDriverWait(browser, 30, 0.1).until(lambda d: d.execute_script(points))
            grown = watch(browser, points, 5, learn)
            assert learn.poll() is None, "the learn ended before the test stopped it"
            assert len(grown) >= 3 and longest_wait(grown) < 2.0, grown
            for plot in ("plot-headline", "plot-knots", "plot-policy"):
                WebDriverWait(browser, 30, 0.1).until(
                    lambda d: d.execute_script(f"const p = document.getElementById('{plot}'); "
                                               "return p.data && p.data.length && p.data[0].x.length"))
            assert browser.find_elements(By.CSS_SELECTOR, "#plot-reward .main-svg")  # drawn, not only given data
        finally:
            learn.send_signal(signal.SIGINT)  # Ctrl-C: a clean stop
            _, errors = learn.communicate(timeout=120)
        assert learn.returncode == 130, errors  # stopped by us, never by a lock the reader held
        assert "locked" not in errors, errors

        browser.find_element(By.ID, "rollout").clear()
        browser.find_element(By.ID, "rollout").send_keys("7\n")
        WebDriverWait(browser, 30, 0.1).until(
            lambda d: "rollout 7" in d.execute_script("return document.getElementById('plot-policy').layout.title.text"))
        assert console_errors(browser) == []

        browser.get(url)
        # read in one script: the page swaps its rows in every second
        rows = lambda: browser.execute_script(  # noqa: E731
            "return Array.from(document.querySelectorAll('#rows tr')).map(r => r.dataset.run)")
        assert rows() == ["2", "1"]
        where = browser.find_element(By.NAME, "where")
        where.send_keys("learner.n_iter < 100")
        browser.find_element(By.ID, "apply").click()
        WebDriverWait(browser, 30, 0.1).until(lambda d: rows() == ["1"])
        assert browser.find_element(By.ID, "total").text == "1"
        assert console_errors(browser) == []


def test_the_compare_and_study_pages_draw_their_plots(browser, tmp_path):
    db = str(tmp_path / "store.db")
    cli("compare", str(experiment(tmp_path, 10)), "--seeds", "1", "--sweep-param", "learner.variance=0.005,0.02",
        "--group", "spread", "--db", db)
    with serving(db) as (url, _):
        browser.get(f"{url}compare?runs=1,2,3")
        WebDriverWait(browser, 30, 0.1).until(
            lambda d: d.execute_script("return document.getElementById('plot-compare-reward').data.length") == 3)
        assert "learner.variance" in browser.find_element(By.ID, "differences").text
        browser.get(f"{url}studies/spread")
        WebDriverWait(browser, 30, 0.1).until(lambda d: d.execute_script(
            "const p = document.getElementById('plot-parallel'); return p.data && p.data[0].dimensions.length"))
        labels = browser.execute_script(
            "return document.getElementById('plot-parallel').data[0].dimensions.map(d => d.label)")
        assert labels == ["learner.variance", "final reward"]
        assert len(browser.find_elements(By.CSS_SELECTOR, "#study tr")) == 1 + 4  # 2 points x evolving, fixed
        assert browser.execute_script("return document.getElementById('plot-savings').data.length") == 2
        assert console_errors(browser) == []


def test_a_poll_waits_for_its_answer_and_longer_after_a_slow_one(browser, tmp_path):
    from evopolctl.store import RolloutStore

    db = str(tmp_path / "store.db")
    RolloutStore(db).close()
    with serving(db) as (url, _):
        browser.get(url)  # loads the dashboard's script
        # two pollers of the page's own: one whose answers take 300 ms, one whose take 10 ms
        browser.execute_script("""
            window.polls = {slow: [], fast: []};
            for (const [name, ms] of [["slow", 300], ["fast", 10]]) {
              every(100, async () => {
                const poll = {start: performance.now()};
                window.polls[name].push(poll);
                await new Promise((done) => setTimeout(done, ms));
                poll.end = performance.now();
              });
            }""")
        time.sleep(5)
        polls = browser.execute_script("return window.polls")
    for name, least in (("slow", 4 * 300), ("fast", 100)):
        done = [p for p in polls[name] if "end" in p]
        assert len(done) >= 3, polls
        for before, after in zip(done, polls[name][1:]):
            # never two at once, and the next only after the wait: 4x a slow answer, else 100 ms
            assert after["start"] - before["end"] >= max(100, 4 * (before["end"] - before["start"])) - 5, polls
            assert after["start"] - before["end"] >= least - 5, polls
    assert len(polls["fast"]) > 3 * len(polls["slow"]), polls
