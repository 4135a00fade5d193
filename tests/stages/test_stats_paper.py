"""stats and paper stages end to end, on a reduced smoke matrix (cheap RepViT cells only; slow: it
runs them, see tests/conftest.py; tests/stages/test_stats_report_fixture.py makes the same checks on
the committed fixture of this run, in the quick group).

The profile below is the smoke profile with a smaller `matrix:` (a subset of the freeze list, so
nothing is exploratory) and 5 latency iterations; it shares the session's smoke store, so the
fetched data, frames, features and tiny bases are reused.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess

import pytest

from graftbench.engine import schedule

from ..conftest import assert_stats_follow_rows, reduced_run
from ..fixtures.mini_fixture import MINI_MATRIX
from .test_train_evaluate import RUN_KEYS


@pytest.fixture(scope="module")
def reported(evaluated, tmp_path_factory):
    return reduced_run("smoke", "mini", MINI_MATRIX, evaluated.store.root, tmp_path_factory.mktemp("profiles"))


def _out(ws, stage):
    return ws.store.out_dir(ws.store.read_ref(ws.profile.name, stage, "_")["key"])


def test_stats_come_from_the_results_log(reported):
    rows = [json.loads(line) for line in (reported.results_dir / "runs.jsonl").read_text().splitlines()]
    stats = json.loads((reported.results_dir / "stats.json").read_text())
    assert_stats_follow_rows(stats, rows)
    assert stats["data_ok"]
    # the digest is over the cells' result rows: the log's lines less what the engine joins in
    own = "".join(json.dumps({k: v for k, v in r.items() if k in RUN_KEYS}, sort_keys=True) + "\n" for r in rows)
    assert stats["source"]["sha256"] == hashlib.sha256(own.encode()).hexdigest()
    assert stats["source"]["results"] == f"results/{reported.profile.name}/runs.jsonl"
    assert stats["study"]["headline_pair"] == ["siglip_base", "dinov2_small"]


def test_stats_outputs_are_reproducible(reported):
    """Same rows, same bytes: stats.json and every generated table and figure (no dates, no host facts)."""
    from graftbench.engine.hashing import tree_digests

    out = _out(reported, "stats")
    before = tree_digests(out)
    report = schedule.run(reported, ["stats"], force=True)
    assert not report.failed, report.failed
    assert tree_digests(_out(reported, "stats")) == before
    pdf = (_out(reported, "paper") / "report.pdf").read_bytes()
    report = schedule.run(reported, ["paper"], force=True)
    assert not report.failed, report.failed
    assert (_out(reported, "paper") / "report.pdf").read_bytes() == pdf


def test_figures_name_their_results(reported):
    gen = _out(reported, "stats") / "generated"
    for name in ("fig_ranking", "fig_native_vs_best", "fig_latency_quality", "fig_loss_curves"):
        assert (gen / f"{name}.png").stat().st_size > 1000 and (gen / f"{name}.pdf").is_file()
    from PIL import Image

    assert "runs.jsonl" in Image.open(gen / "fig_ranking.png").info["Source"]


def test_report_pdf_renders_and_says_what_smoke_is(reported, tmp_path):
    pdf = reported.results_dir / "report.pdf"
    assert pdf.is_file()
    for tool in ("pdftoppm", "pdftotext"):
        if shutil.which(tool) is None:
            pytest.fail(f"{tool} missing: scripts/setup.sh installs poppler-utils")
    subprocess.run(["pdftoppm", "-png", "-r", "60", "-f", "1", "-l", "1", str(pdf), str(tmp_path / "page")], check=True)
    page = next(tmp_path.glob("page*.png"))
    from PIL import Image

    assert Image.open(page).size[0] > 300
    text = subprocess.run(["pdftotext", str(pdf), "-"], capture_output=True, text=True, check=True).stdout
    assert "random weights" in text and "synthetic" in text
    assert "Verification" in text


def test_verify_profile_compares_with_the_released_numbers(reported):
    from graftbench.verify_study import check_results

    rows = {r["id"]: r for r in check_results(reported)}
    assert rows["result:smolvla.spatial.siglip_base"]["recomputed"] == "not run"
    assert rows["top1:smolvla.spatial"]["recomputed"] == "repvit_m1"  # the only encoder run
    assert rows["top1:smolvla.spatial"]["status"] == "fail"
    assert rows["data:spatial"]["status"] == "pass" and rows["stamps:freeze_digest"]["status"] == "pass"


def test_report_html_is_published_beside_the_last_run(reported):
    """The browse stage through the engine: results/<profile>/report.html, one section per row of the
    results log, and last_run.js beside it naming the same evaluate artifacts (tests/stages/test_browse.py
    opens the page in a browser)."""
    from graftbench.engine import lastrun

    report = schedule.run(reported, ["browse"])
    assert not report.failed, report.failed
    rows = [json.loads(line) for line in (reported.results_dir / "runs.jsonl").read_text().splitlines()]
    page = reported.results_dir / "report.html"
    assert page.read_text().count('<section class="cell"') == len(rows)
    run = lastrun.read(reported.results_dir / lastrun.NAME)
    browse = next(n for n in run["nodes"] if n["stage"] == "browse")
    assert browse["outputs"]["report.html"] == hashlib.sha256(page.read_bytes()).hexdigest()
    assert {n["key"] for n in run["nodes"] if n["stage"] == "evaluate"} == {r["cache_key"] for r in rows}
    assert browse["critical"] and run["timeline"]["critical_path"][-1] == "browse"
