"""The stats, resources and paper stages on the committed `mini` fixture (tests/fixtures/mini/: the
results rows, MCAP logs, controls, latency and manifests of three real smoke cells), in seconds.

The same checks as tests/stages/test_stats_paper.py, which runs those cells end to end in the slow
group; what needs the fetched datasets themselves (the stats stage re-hashes them) is checked
there only. tests/test_slow_rederive.py re-derives the fixture and compares it with these files.
"""

from __future__ import annotations

import hashlib
import json
import math
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

from graftbench.engine.context import StageContext, Upstream
from graftbench.recipe import mcap_log
from tests.conftest import assert_stats_follow_rows
from tests.fixtures.mini_fixture import FOLDER
from tests.stages.test_train_evaluate import PROVENANCE, RUN_KEYS, TRAIN_KEYS

ROOT = Path(__file__).resolve().parents[2]
NODES = json.loads((FOLDER / "nodes.json").read_text())
# the cells in the engine's order (that of the published log): the stats stage digests their rows in it
CELLS = [
    ",".join(f"{axis}={row[axis]}" for axis in ("backbone", "suite", "encoder", "seed", "protocol"))
    for row in map(json.loads, (FOLDER / "runs.jsonl").read_text().splitlines())
]


def _cell(cell_id: str) -> dict:
    cell = dict(kv.split("=") for kv in cell_id.split(","))
    return {**cell, "seed": int(cell["seed"])}


def _smoke_profile():
    """The smoke profile's typed model, as the engine gives it to a stage (`ctx.cfg`); the fixture's
    recorded params must still be its values, else the fixture is stale (re-derive it)."""
    from graftbench.engine.config import get_path, load_pipeline, load_profile

    profile = load_profile(ROOT / "profiles" / "smoke.yaml", load_pipeline(ROOT / "pipeline.yaml"), roots=[ROOT])
    for stage in ("stats", "resources", "paper"):
        for key, value in NODES[stage]["params"].items():
            assert get_path(profile.data, key) == value, f"{stage} reads {key}: the fixture is stale"
    return profile.typed


def _ctx(stage: str, upstream: dict, out: Path, scratch: Path | None = None, history=()) -> StageContext:
    node = NODES[stage]
    out.mkdir(parents=True)
    return StageContext(
        stage=stage,
        cell=None,
        cell_id=None,
        params=node["params"],
        upstream={k: [Upstream(*u) for u in v] for k, v in upstream.items()},
        out=out,
        profile=NODES["profile"],
        profile_path=ROOT / "profiles" / "smoke.yaml",
        root=ROOT,
        exploratory=node["exploratory"],
        freeze=yaml.safe_load((ROOT / "freeze.yaml").read_text()),
        key=node["key"],
        store_root=out.parent,
        scratch=scratch,
        history=list(history),
        typed=_smoke_profile(),
    )


def run_stats(folder: Path, run: str = "") -> Path:
    """stages.stats on the fixture's inputs (copied to folder/inputs once), into folder/stats<run>."""
    from stages import stats

    inputs = folder / "inputs"
    for name in ("controls", "latency", "fetch"):
        (inputs / name).mkdir(parents=True, exist_ok=True)
    shutil.copyfile(FOLDER / "controls.json", inputs / "controls" / "controls.json")
    shutil.copyfile(FOLDER / "latency.json", inputs / "latency" / "latency.json")
    shutil.copyfile(FOLDER / "datasets.json", inputs / "fetch" / "datasets.json")
    upstream = {
        "evaluate": [(c, _cell(c), FOLDER / "evaluate" / c) for c in CELLS],
        "controls": [(None, None, inputs / "controls")],
        "latency": [(None, None, inputs / "latency")],
        "fetch": [(None, None, inputs / "fetch")],
    }
    stats.run(_ctx("stats", upstream, folder / f"stats{run}"))
    return folder / f"stats{run}"


def run_report(folder: Path, run: str = "") -> Path:
    """stats, resources and paper on the fixture; returns the paper stage's output folder."""
    from stages import paper, resources

    stats_out = run_stats(folder, run)
    history = json.loads((FOLDER / "history.json").read_text())
    upstream = {
        "evaluate": [(c, _cell(c), FOLDER / "evaluate" / c) for c in CELLS],
        "controls": [(None, None, folder / "inputs" / "controls")],
        "latency": [(None, None, folder / "inputs" / "latency")],
        "stats": [(None, None, stats_out)],
    }
    resources.run(_ctx("resources", upstream, folder / f"resources{run}", history=history))
    upstream = {"stats": [(None, None, stats_out)], "resources": [(None, None, folder / f"resources{run}")]}
    paper.run(_ctx("paper", upstream, folder / f"paper{run}", scratch=folder / f"scratch{run}"))
    return folder / f"paper{run}"


@pytest.fixture(scope="module")
def reported(tmp_path_factory):
    folder = tmp_path_factory.mktemp("mini")
    return folder, run_report(folder)


def _rows() -> list[dict]:
    return [json.loads(line) for line in (FOLDER / "runs.jsonl").read_text().splitlines()]


def test_stats_come_from_the_results_log(reported):
    folder, _ = reported
    rows = _rows()
    stats = json.loads((folder / "stats" / "stats.json").read_text())
    assert_stats_follow_rows(stats, rows)
    # the fixture holds fetch's index, not the datasets: the re-hash finds none (test_stats_paper
    # checks data_ok on the real run)
    assert [r["id"] for r in stats["data"]] == ["data:object", "data:spatial"]
    own = "".join(json.dumps({k: v for k, v in r.items() if k in RUN_KEYS}, sort_keys=True) + "\n" for r in rows)
    assert stats["source"]["sha256"] == hashlib.sha256(own.encode()).hexdigest()
    assert stats["source"]["results"] == f"results/{NODES['profile']}/runs.jsonl"
    assert stats["study"]["headline_pair"] == ["siglip_base", "dinov2_small"]


def test_stats_outputs_are_reproducible(reported):
    """Same rows, same bytes: stats.json and every generated table and figure; the same PDF."""
    from graftbench.engine.hashing import tree_digests

    folder, pdf = reported
    again = run_report(folder, "-again")
    assert tree_digests(folder / "stats-again") == tree_digests(folder / "stats")
    assert (again / "report.pdf").read_bytes() == (pdf / "report.pdf").read_bytes()


def test_figures_name_their_results(reported):
    folder, _ = reported
    gen = folder / "stats" / "generated"
    for name in ("fig_ranking", "fig_native_vs_best", "fig_latency_quality", "fig_loss_curves"):
        assert (gen / f"{name}.png").stat().st_size > 1000 and (gen / f"{name}.pdf").is_file()
    from PIL import Image

    assert "runs.jsonl" in Image.open(gen / "fig_ranking.png").info["Source"]


def test_report_pdf_renders_and_says_what_smoke_is_and_what_it_leaves_out(reported, tmp_path):
    _, out = reported
    pdf = out / "report.pdf"
    for tool in ("pdftoppm", "pdftotext"):
        if shutil.which(tool) is None:
            pytest.fail(f"{tool} missing: scripts/setup.sh installs poppler-utils")
    subprocess.run(["pdftoppm", "-png", "-r", "60", "-f", "1", "-l", "1", str(pdf), str(tmp_path / "page")], check=True)
    from PIL import Image

    assert Image.open(next(tmp_path.glob("page*.png"))).size[0] > 300
    text = subprocess.run(["pdftotext", str(pdf), "-"], capture_output=True, text=True, check=True).stdout
    assert "random weights" in text and "synthetic" in text
    assert "Verification" in text
    first = subprocess.run(["pdftotext", "-l", "1", str(pdf), "-"], capture_output=True, text=True, check=True).stdout
    flat = " ".join(first.split())
    assert "What this run leaves out" in flat and "This run has 3 of the 70 cells" in flat


def test_coverage_counts_what_ran(reported):
    folder, _ = reported
    cov = json.loads((folder / "stats" / "stats.json").read_text())["coverage"]
    assert cov["registered"] == 70 and cov["run"] == 3 and cov["rest"] is None
    p1 = next(p for p in cov["protocols"] if p["protocol"] == "P1")
    assert p1["run"] == 3 and p1["run_only"]["encoder"] == ["repvit_m1"]
    assert all(p["run"] == 0 for p in cov["protocols"] if p["protocol"] != "P1")


def test_verify_compares_the_fixture_rows_with_the_released_numbers():
    from graftbench.stats import released
    from graftbench.stats.compare import compare

    values = released.load(ROOT / "paper" / "released.yaml")["values"]
    rows = {r["id"]: r for r in compare(_rows(), values, NODES["profile"], source="runs.jsonl", caveat="fixture")}
    assert rows["result:smolvla.spatial.siglip_base"]["recomputed"] == "not run"
    assert rows["top1:smolvla.spatial"]["recomputed"] == "repvit_m1"  # the only encoder run
    assert rows["top1:smolvla.spatial"]["status"] == "fail"


def test_results_log_rows_and_cell_outputs():
    """The published rows (the cells' own fields and the provenance the engine joins in), and the
    files of each cell: what test_train_evaluate checks on the real run."""
    rows = _rows()
    for r in rows:
        assert set(r) >= RUN_KEYS | PROVENANCE, (RUN_KEYS | PROVENANCE) - set(r)
        assert math.isfinite(r["val_mse"]) and r["val_mse"] > 0 and r["exploratory"] is False
        assert r["notes"]["train"]["wall_s"] > 0 and r["notes"]["train"]["resumed_from"] == 0
        assert r["notes"]["train"]["peak_rss_mb"] > 0 and r["notes"]["evaluate"]["device"] in ("cpu", "cuda")
        n = sum(e["n"] for e in r["per_episode"].values())
        assert n == r["n_windows"] * 50 * 7
        assert sum(e["sse"] for e in r["per_episode"].values()) / n == pytest.approx(r["val_mse"], rel=1e-6)
    for cell in CELLS:
        row = json.loads((FOLDER / "evaluate" / cell / "run.json").read_text())
        assert set(row) == RUN_KEYS, set(row) ^ RUN_KEYS
        summary = json.loads((FOLDER / "train" / cell / "train.json").read_text())
        assert set(summary) == TRAIN_KEYS, set(summary) ^ TRAIN_KEYS
        losses = mcap_log.read(FOLDER / "evaluate" / cell / "run.mcap", "/train/loss")
        preds = mcap_log.read(FOLDER / "evaluate" / cell / "run.mcap", "/eval/prediction")
        assert [m["step"] for m in losses] == list(range(1, row["steps"] + 1))
        assert len(preds) == row["n_windows"] and len(preds[0]["pred"]) == 50 and len(preds[0]["pred"][0]) == 7
