"""The report leads with the answer and every image loads in a real browser; report --all."""

import html.parser
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from evopolctl.groups import VARIANTS
from evopolctl.report.figures import COLOURS
from evopolctl.report.stamp import STAMP

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


class Page(html.parser.HTMLParser):
    """The body's top-level tags in order, the headline table's rows, every link and image."""

    def __init__(self, text: str):
        super().__init__()
        self.tags, self.rows, self.links, self.images, self._depth, self._cell = [], [], [], [], 0, None
        self._table = 0
        self.feed(text)

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if self._depth == 1:
            self.tags.append(tag)
        if tag == "body" or self._depth:
            self._depth += 1
        if tag == "table":
            self._table += 1
        if tag == "tr" and self._table == 1 and len(self.tags) == 2:
            self.rows.append([])
        if tag == "td" and self.rows and self._table == 1 and len(self.tags) == 2:
            self._cell = ""
        if tag == "a":
            self.links.append(attrs["href"])
        if tag == "img":
            self.images.append(attrs["src"])

    def handle_endtag(self, tag):
        if self._depth:
            self._depth -= 1
        if tag == "td" and self._cell is not None:
            self.rows[-1].append(self._cell)
            self._cell = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell += data


def browser_images(page: Path, tmp_path: Path) -> dict[str, bool]:
    """Open ``page`` in headless Chromium; which images loaded (src -> decoded with a width)."""
    probe = page.with_name("probe-" + page.name)
    probe.write_text(page.read_text().replace("</body>", (
        "<script>window.addEventListener('load', () => { const p = document.createElement('pre');"
        " p.id = 'probe'; p.textContent = JSON.stringify([...document.images].map("
        "i => [i.getAttribute('src'), i.complete && i.naturalWidth > 0])); document.body.appendChild(p); });"
        "</script></body>")))
    try:
        proc = subprocess.run(
            [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking",
             "--disable-component-update", "--disable-sync", f"--user-data-dir={tmp_path / 'chromium'}",
             "--virtual-time-budget=15000", "--dump-dom", probe.as_uri()],
            capture_output=True, text=True, timeout=120)
    finally:
        probe.unlink()
    start = proc.stdout.index('<pre id="probe">') + len('<pre id="probe">')
    return dict(json.loads(proc.stdout[start:proc.stdout.index("</pre>", start)]))


@pytest.fixture(scope="module")
def walking_report(walking_store, tmp_path_factory):
    out = tmp_path_factory.mktemp("walking-report")
    proc = subprocess.run([sys.executable, "-m", "evopolctl.cli", "report", "2", "--out", str(out), "--db", str(walking_store / "runs" / "evopol.db")],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return out


@pytest.mark.slow
def test_the_walking_report_leads_with_the_headline_and_links_every_file(walking_report):
    page = Page((walking_report / "index.html").read_text())
    summary = json.loads((walking_report / "summary.json").read_text())
    assert page.tags[:3] == ["h1", "table", "ul"]  # the title, the answer, the links; then the figures
    rows = dict(page.rows)
    assert rows["best energy"] == f"{summary['best_energy']:.3f} J per cycle, rollout {summary['best_rollout']}"
    assert rows["saving vs initial"].startswith(f"{100 * summary['saving_vs_initial']:.1f} %")
    saving = summary["best_constant"]["learned_saving_vs_best_constant"]
    assert rows["saving vs the best constant height"].startswith(f"{100 * saving:.1f} %")
    assert rows["falls"].startswith(f"{summary['n_falls']} falls")
    assert rows["ZMP of the best"].startswith(f"{100 * summary['best_zmp_inside_fraction']:.1f} %")
    assert f"limit {summary['deflection_limit_deg']:g} deg" in rows["spring deflection of the best"]
    assert {"saving, evolving", "saving, fixed", "saving, cma"} <= set(rows)
    files = {p.name for p in walking_report.iterdir()} - {STAMP}  # the stamp is for report --all, not the reader
    assert set(page.links) == files - {"index.html"}  # every figure (and the JSON) is linked
    assert {f for f in files if f.endswith((".png", ".gif"))} == set(page.images)


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (.ci/run installs it)")
def test_every_image_of_the_report_loads_in_a_headless_browser(walking_report, tmp_path):
    loaded = browser_images(walking_report / "index.html", tmp_path)
    assert len(loaded) >= 10 and all(loaded.values()), loaded


@pytest.mark.slow
def test_the_function_report_gives_the_final_reward_against_the_fixed_baseline(run_cli, small_function, db, tmp_path):
    code, out, err = run_cli("compare", str(small_function), "--seeds", "2", "--db", db, "--json")
    assert code == 0, err
    doc = json.loads(out)
    code, _, err = run_cli("report", "3", "--out", str(tmp_path / "r"), "--db", db)
    assert code == 0, err
    page = Page((tmp_path / "r" / "index.html").read_text())
    rows = dict(page.rows)
    fixed, evolving = doc["variants"]["fixed"]["final_mean"], doc["variants"]["evolving"]["final_mean"]
    assert page.tags[:2] == ["h1", "table"]
    assert rows["final reward, fixed"].startswith(f"{fixed:.4g} +- ") and "over 2 seeds" in rows["final reward, fixed"]
    assert rows["evolving vs the fixed baseline"].startswith(f"{evolving - fixed:+.4g} final reward")


def test_each_variant_has_its_own_colour():
    assert set(VARIANTS) <= set(COLOURS) and len(set(COLOURS.values())) == len(COLOURS)


@pytest.mark.slow
def test_report_all_indexes_every_run_and_group_and_refreshes(run_cli, small_function, db, tmp_path):
    out = tmp_path / "all"
    run_cli("compare", str(small_function), "--seeds", "1", "--group", "g", "--db", db)
    run_cli("learn", str(small_function), "--name", "solo", "--db", db)
    run_cli("learn", str(small_function), "--name", "[empty]", "--rollouts", "1", "--db", db)
    code, _, err = run_cli("report", "--all", "--out", str(out), "--db", db)
    assert code == 0, err
    assert err.count(": drawn") == 4
    page = Page((out / "index.html").read_text())
    assert all((out / link).is_file() for link in page.links)  # every link leads to a report
    overview = json.loads((out / "overview.json").read_text())
    assert [r["name"] for r in overview["runs"]] == ["g-fixed-s0", "g-evolving-s0", "solo", "[empty]"]
    assert [r["report"] for r in overview["runs"]] == ["1/index.html", "2/index.html", "3/index.html", "4/index.html"]
    assert overview["groups"][0]["group"] == "g" and set(overview["groups"][0]["variants"]) == {"fixed", "evolving"}
    text = (out / "index.html").read_text()
    assert "[empty]" in text and "g-evolving-s0" in text
    # rerun: nothing changed, nothing redrawn; a run added to the group redraws the group's runs only
    code, _, err = run_cli("report", "--all", "--out", str(out), "--db", db)
    assert err.count(": current") == 4
    run_cli("compare", str(small_function), "--seeds", "1", "--seed-base", "1", "--group", "g", "--db", db)
    code, _, err = run_cli("report", "--all", "--out", str(out), "--db", db)
    assert "run 3 (solo): current" in err and "run 1 (g-fixed-s0): drawn" in err and "run 6 (g-evolving-s1): drawn" in err
    run_cli("runs", "delete", "solo", "--yes", "--db", db)
    run_cli("report", "--all", "--out", str(out), "--db", db)
    assert "solo" not in [r["name"] for r in json.loads((out / "overview.json").read_text())["runs"]]
    code, _, err = run_cli("report", "1", "--all", "--db", db)
    assert code == 2 and "one RUN, or give --all" in err


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (.ci/run installs it)")
def test_report_all_images_load_in_the_browser_from_the_index(run_cli, small_function, db, tmp_path):
    run_cli("learn", str(small_function), "--db", db)
    out = tmp_path / "all"
    assert run_cli("report", "--all", "--out", str(out), "--db", db)[0] == 0
    loaded = browser_images(out / "1" / "index.html", tmp_path)
    assert set(loaded) == {"rollouts.png", "rewards.png"} and all(loaded.values())
