"""The report to browse (stages/browse.py, graftbench.stats.html_report; docs/browse.md), built from
the committed `mini` fixture (three real smoke cells) and opened from file:// in a real headless
Chromium (Debian's package, driven by Playwright with the system browser: no browser download).

The page's volatile half, last_run.js, is the engine's own document (graftbench.engine.lastrun)
made from the fixture's manifests (history.json: the execution facts of the real run's nodes) and
its results log (each cell's cache key and commit). A screenshot of the page is left in
ci-artifacts/report-html.png for a person to look at (.ci/run says so).
"""

from __future__ import annotations

import hashlib
import json
import shutil
import types
from pathlib import Path

import pytest
import yaml

from graftbench.engine import lastrun
from graftbench.engine.context import StageContext, Upstream
from graftbench.engine.errors import ConfigError
from tests.fixtures.mini_fixture import FOLDER
from tests.stages.test_stats_report_fixture import CELLS, _cell, run_stats

ROOT = Path(__file__).resolve().parents[2]
CHROMIUM = Path("/usr/bin/chromium")
SCREENSHOT = ROOT / "ci-artifacts" / "report-html.png"
ROWS = [json.loads(line) for line in (FOLDER / "runs.jsonl").read_text().splitlines()]
MAX_BYTES = 2 * 1024 * 1024  # issue 31: the tour's page under 2 MB


def _browse(stats_out: Path, inputs: Path, out: Path, evaluate: Path = FOLDER / "evaluate") -> Path:
    """stages.browse on the fixture's cells and a stats output; returns the page's path."""
    from stages import browse

    out.mkdir(parents=True)
    upstream = {
        "evaluate": [Upstream(c, _cell(c), evaluate / c) for c in CELLS],
        "train": [Upstream(c, _cell(c), FOLDER / "train" / c) for c in CELLS],
        "controls": [Upstream(None, None, inputs / "controls")],
        "fetch": [Upstream(None, None, inputs / "fetch")],
        "stats": [Upstream(None, None, stats_out)],
    }
    ctx = StageContext(
        stage="browse",
        cell=None,
        cell_id=None,
        params={},
        upstream=upstream,
        out=out,
        profile="mini",
        profile_path=ROOT / "profiles" / "smoke.yaml",
        root=ROOT,
        exploratory=False,
        freeze=yaml.safe_load((ROOT / "freeze.yaml").read_text()),
        key="0" * 64,
        store_root=out.parent,
    )
    browse.run(ctx)
    return out / "report.html"


def _needs() -> dict[str, list[str]]:
    return {
        name: spec.get("needs", [])
        for name, spec in yaml.safe_load((ROOT / "pipeline.yaml").read_text())["stages"].items()
    }


def _cell_of(cell_id: str | None) -> dict:
    return dict(kv.split("=") for kv in cell_id.split(",")) if cell_id else {}


def last_run_doc() -> dict:
    """The engine's last_run document for the fixture's run: its nodes' manifests as history.json
    recorded them (times, memory, hosts), the evaluate cells' keys, commits and run.json digests
    from the results log and the fixture's files; what each node reads from pipeline.yaml."""
    history = json.loads((FOLDER / "history.json").read_text())
    rows = {",".join(f"{a}={r[a]}" for a in ("backbone", "suite", "encoder", "seed", "protocol")): r for r in ROWS}
    needs, nodes = _needs(), []
    for h in history:
        row = rows.get(h["cell_id"]) if h["stage"] == "evaluate" else None
        own = _cell_of(h["cell_id"])
        reads = [
            u["node"]
            for u in history
            if u["stage"] in needs[h["stage"]] and all(_cell_of(u["cell_id"]).get(k, v) == v for k, v in own.items())
        ]
        outputs = {}
        if row is not None:
            outputs["run.json"] = hashlib.sha256(
                (FOLDER / "evaluate" / h["cell_id"] / "run.json").read_bytes()
            ).hexdigest()
        manifest = types.SimpleNamespace(
            key=row["cache_key"] if row else hashlib.sha256(h["node"].encode()).hexdigest(),
            execution=h["execution"],
            git={"commit": ROWS[0]["commit"], "describe": ROWS[0]["describe"], "dirty": ROWS[0]["dirty"]},
            outputs=outputs,
            freeze_digest=ROWS[0]["freeze_digest"],
            exploratory=h["exploratory"],
        )
        nodes.append(lastrun.node_facts(h["node"], h["stage"], h["cell_id"], "computed", manifest, reads, ["run.json"]))
    started = min(lastrun._ts(h["execution"]["started"]) for h in history)
    ended = max(lastrun._ts(h["execution"]["ended"]) for h in history)
    record = {
        "profile": "mini",
        "started": history[0]["execution"]["started"],
        "ended": max(h["execution"]["ended"] for h in history),
        "wall_s": round(ended - started, 3),
    }
    return lastrun.document(record, nodes, list(_needs()), started)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """(folder, page): the stats stage on the fixture, then the browse stage, with last_run.js beside it."""
    folder = tmp_path_factory.mktemp("browse")
    stats_out = run_stats(folder)
    page = _browse(stats_out, folder / "inputs", folder / "browse")
    site = folder / "site"
    site.mkdir()
    shutil.copyfile(page, site / "report.html")
    (site / lastrun.NAME).write_text(lastrun.script(last_run_doc()))
    return folder, site / "report.html"


@pytest.fixture(scope="module")
def browser():
    if not CHROMIUM.is_file():
        pytest.fail(f"{CHROMIUM} missing: scripts/setup.sh installs Debian's chromium (scripts/apt-packages.txt)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=["--no-sandbox"])
        yield b
        b.close()


def _open(browser, path: Path):
    """A page at file://path, with every console error and uncaught exception collected."""
    page = browser.new_page(viewport={"width": 1280, "height": 900})
    errors: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(path.as_uri())
    page.wait_for_selector("body[data-ready=true]")
    return page, errors


def _visible_rows(page) -> list[dict]:
    return page.eval_on_selector_all(
        "#results-table tbody tr",
        "rows => rows.filter(r => !r.hidden).map(r => ({...r.dataset, mse: parseFloat(r.cells[5].dataset.value)}))",
    )


def test_the_page_loads_from_disk_and_sorts_and_filters_its_results(built, browser):
    _, path = built
    page, errors = _open(browser, path)
    assert errors == []
    assert len(_visible_rows(page)) == len(ROWS) == 3  # one row per line of runs.jsonl
    assert page.inner_text("#results-count") == "3 of 3 runs shown"
    header = page.locator('#results-table th[data-key="val_mse"] button')
    header.click()
    mse = [r["mse"] for r in _visible_rows(page)]
    assert mse == sorted(mse) and page.get_attribute('th[data-key="val_mse"]', "aria-sort") == "ascending"
    header.click()
    assert [r["mse"] for r in _visible_rows(page)] == sorted(mse, reverse=True)
    page.locator('#results-table th[data-key="backbone"] button').click()
    assert [r["backbone"] for r in _visible_rows(page)] == ["pi05", "smolvla", "smolvla"]
    page.select_option('select[name="backbone"]', "smolvla")
    assert {r["backbone"] for r in _visible_rows(page)} == {"smolvla"} and len(_visible_rows(page)) == 2
    page.select_option('select[name="seed"]', "43")
    assert [(r["backbone"], r["seed"]) for r in _visible_rows(page)] == [("smolvla", "43")]
    assert page.inner_text("#results-count") == "1 of 3 runs shown"
    page.select_option('select[name="backbone"]', "pi05")
    assert _visible_rows(page) == []
    for axis in ("backbone", "seed"):
        page.select_option(f'select[name="{axis}"]', "")
    assert len(_visible_rows(page)) == 3
    for axis in ("suite", "encoder", "protocol"):
        assert page.locator(f'select[name="{axis}"] option').count() >= 2  # "all" and the values
    assert errors == []
    page.close()


def test_every_figure_and_cell_section_renders(built, browser):
    folder, path = built
    page, errors = _open(browser, path)
    pngs = [n for n in json.loads((folder / "stats" / "stats.json").read_text())["generated"] if n.endswith(".png")]
    figures = page.eval_on_selector_all("#figures figure img", "imgs => imgs.map(i => [i.complete, i.naturalWidth])")
    assert len(figures) == len(pngs) == 5 and all(done and width > 300 for done, width in figures)
    sections = page.locator("section.cell")
    assert sections.count() == len(ROWS)
    for i in range(sections.count()):
        cell = sections.nth(i)
        loss = cell.locator("svg.loss")
        assert loss.bounding_box()["width"] > 200 and loss.locator("polyline").count() == 1
        windows = cell.locator("svg.window")
        assert windows.count() == 3  # the first window of each of three validation episodes
        assert windows.first.locator("polyline").count() == 14  # 7 action dimensions, predicted and true
        assert "graftbench run evaluate --profile mini --only" in cell.locator("pre.commands").inner_text()
        assert "graftbench inspect" in cell.locator("pre.commands").inner_text()
    controls = page.locator("#controls-table tr")
    assert controls.count() == 1 + 2  # header, smolvla/spatial, pi05/object
    assert page.locator("#signal li.signal").count() == 2  # the smoke signal per backbone (no control ran here)
    assert "follow" in page.inner_text("#verify-claims")
    assert errors == []
    page.close()


def test_the_caution_is_the_first_thing_on_the_page(built, browser):
    folder, path = built
    page, errors = _open(browser, path)
    note = json.loads((folder / "stats" / "stats.json").read_text())["note"]
    assert "carry no meaning" in note
    caution = page.locator("#caution")
    assert caution.is_visible() and note in caution.inner_text() and "Read this first." in caution.inner_text()
    assert caution.bounding_box()["y"] < page.locator("#results").bounding_box()["y"]
    assert caution.bounding_box()["y"] < 200  # above the fold, as the PDF's first-page box
    assert "This run has 3 of the 70 cells" in page.inner_text("#coverage")
    SCREENSHOT.parent.mkdir(exist_ok=True)
    page.screenshot(path=str(SCREENSHOT), full_page=True)
    assert SCREENSHOT.stat().st_size > 10_000
    assert errors == []
    page.close()


def test_the_timeline_and_provenance_come_from_last_run_js(built, browser):
    _, path = built
    doc = lastrun.read(path.parent / lastrun.NAME)
    page, errors = _open(browser, path)
    assert page.locator("#timeline-svg rect.bar").count() == len(doc["nodes"])
    assert page.locator("#timeline-svg rect.critical").count() == len(doc["timeline"]["critical_path"]) > 1
    assert doc["timeline"]["critical_path"][-1].startswith("stats")  # the last node of the fixture's run
    assert "Critical path" in page.inner_text("#critical-path")
    manifests = {h["node"]: h["execution"] for h in json.loads((FOLDER / "history.json").read_text())}
    for row in ROWS:
        cell_id = ",".join(f"{a}={row[a]}" for a in ("backbone", "suite", "encoder", "seed", "protocol"))
        key = page.locator(f'td[data-node="evaluate[{cell_id}]"][data-fact="key"]')
        assert key.inner_text() == row["cache_key"]
        cost = page.locator(f'td[data-node="train[{cell_id}]"][data-fact="cost"]').inner_text()
        train = manifests[f"train[{cell_id}]"]
        assert cost == f"{train['wall_s']:.1f} s / {train['cpu_s']:.1f} s, {int(train['peak_rss_mb'] + 0.5)} MB"
        commit = page.locator(f'td[data-node="evaluate[{cell_id}]"][data-fact="commit"]').inner_text()
        assert commit.startswith(row["commit"][:12])
    assert page.locator(".match.ok").count() == len(ROWS)  # the page's rows are the last run's artifacts
    assert errors == []
    page.close()


def test_without_last_run_js_the_page_says_where_it_comes_from(built, browser, tmp_path):
    _, path = built
    shutil.copyfile(path, tmp_path / "report.html")
    page, errors = _open(browser, tmp_path / "report.html")
    assert [e for e in errors if "ERR_FILE_NOT_FOUND" not in e] == []  # the missing script is the only error
    assert "No last_run.js beside this page" in page.inner_text("#timeline-body")
    assert page.locator("td[data-fact=key]").first.inner_text() == "no last_run.js"
    assert len(_visible_rows(page)) == 3
    page.close()


def test_the_page_is_deterministic_small_and_holds_no_volatile_fact(built, tmp_path):
    folder, path = built
    again = _browse(folder / "stats", folder / "inputs", tmp_path / "again")
    assert again.read_bytes() == path.read_bytes()
    text = path.read_text()
    assert len(text.encode()) < MAX_BYTES / 2  # three cells; the tour's 17 stay under 2 MB (docs/browse.md)
    history = json.loads((FOLDER / "history.json").read_text())
    for h in history:  # no time, host or memory of the run went into the stage's output
        assert h["execution"]["started"] not in text and h["execution"]["ended"] not in text
    assert history[0]["execution"]["host"]["hostname"] not in text.replace("<", " ").split()
    for row in ROWS:
        assert row["cache_key"] not in text and row["commit"] not in text
    assert "http://" not in text.replace("http://www.w3.org/2000/svg", "") and "https://" not in text


def test_a_damaged_input_is_one_line_naming_the_file(built, tmp_path):
    folder, _ = built
    evaluate = tmp_path / "evaluate"
    shutil.copytree(FOLDER / "evaluate", evaluate)
    (evaluate / CELLS[0] / "run.json").write_text('{"backbone": ')
    with pytest.raises(ConfigError) as err:
        _browse(folder / "stats", folder / "inputs", tmp_path / "out", evaluate=evaluate)
    assert str(evaluate / CELLS[0] / "run.json") in str(err.value) and "\n" not in str(err.value)
    assert "graftbench run evaluate" in str(err.value)


def test_real_suites_are_held_to_the_papers_printed_gaps_and_cells_name_their_locked_commits(built):
    """On suites that are not synthetic there is no smoke signal: each gap is shown beside the one the
    paper printed (a pass has its sign); a profile with remote inputs names each cell's locked commits."""
    from graftbench import lock
    from graftbench.stats import html_report, released

    folder, _ = built
    stats = json.loads((folder / "stats" / "stats.json").read_text())
    controls = json.loads((FOLDER / "controls.json").read_text())
    controls["gaps"]["smolvla/spatial"].update(vision_gap=0.2, shuffle_gap=-0.1)
    claims = released.load(ROOT / "paper" / "released.yaml")["claims"]
    cells = [
        html_report.CellData(
            c, json.loads((FOLDER / "evaluate" / c / "run.json").read_text()), "0" * 64, [1.0, 0.5], [], 2
        )
        for c in CELLS
    ]
    page = html_report.build(
        html_report.PageData(
            profile="rehearsal",
            results="results/rehearsal/runs.jsonl",
            stats=stats,
            controls=controls,
            datasets={"spatial": {"kind": "hub", "standin": True}, "object": {"kind": "hub", "standin": True}},
            lock=lock.load(ROOT, "rehearsal"),
            printed_gaps={c["id"]: str(c["released"]) for c in claims if c["id"].startswith("sanity.")},
            figures=[],
            cells=cells,
        )
    )
    assert "Against the paper" in page and "The smoke signal" not in page
    assert '+20.0%</td><td>+12.77%</td><td><span class="badge pass">' in page  # the sign the paper printed
    assert '-10.0%</td><td>+48.49%</td><td><span class="badge fail">' in page
    inputs = lock.load(ROOT, "rehearsal")["inputs"]
    assert inputs["timm/repvit_m1.dist_in1k"]["revision"] in page and inputs["lerobot/pi05_base"]["revision"] in page
    assert "(stand-in)" in page and "No validation predictions" in page
