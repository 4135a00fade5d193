"""Bad input to every command is one line on stderr ("graftbench: ...") and the exit code of its
class (docs/errors.md), never a traceback. Status / dry-run level only: nothing trains."""

from __future__ import annotations

import errno
import json
import shutil
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest
import yaml

from graftbench import cli
from graftbench.engine.errors import ConfigError, FreezeViolation, GraftbenchError, StoreError
from graftbench.records import Cell
from tests.conftest import copy_study

ROOT = Path(__file__).resolve().parents[1]
CELL = "backbone=smolvla,suite=spatial,encoder=siglip_base,seed=42,protocol=P1"


@pytest.fixture(scope="module")
def repo(tmp_path_factory) -> Path:
    """A copy of the repository's declarations (no src/: the installed package runs)."""
    root = tmp_path_factory.mktemp("repo")
    copy_study(root, locks=True)
    smoke = yaml.safe_load((root / "profiles" / "smoke.yaml").read_text())
    smoke["train"]["stepz"] = smoke["train"].pop("steps")
    smoke["name"] = "stepz"
    (root / "profiles" / "stepz.yaml").write_text(yaml.safe_dump(smoke))
    return root


def graftbench(repo: Path, *argv: str, where: bool = True) -> subprocess.CompletedProcess:
    places = ["--root", str(repo), "--store", str(repo / "store"), "--results", str(repo / "results")] if where else []
    proc = subprocess.run(
        [sys.executable, "-m", "graftbench.cli", *argv, *places], capture_output=True, text=True, timeout=120, cwd=repo
    )
    assert "Traceback" not in proc.stderr, proc.stderr
    return proc


def one_line(proc: subprocess.CompletedProcess, code: int) -> str:
    """The error line, checked: the exit code, one `graftbench:` line, and it is the last one."""
    assert proc.returncode == code, (proc.returncode, proc.stderr)
    lines = [line for line in proc.stderr.splitlines() if line.startswith("graftbench:")]
    assert len(lines) == 1 and proc.stderr.rstrip().endswith(lines[0]), proc.stderr
    return lines[0]


# ---- through the command line --------------------------------------------------------------
@pytest.mark.parametrize("verb", ["run", "status"])
def test_unknown_stage_lists_the_stages(repo, verb):
    line = one_line(graftbench(repo, verb, "trian"), 2)
    assert "unknown stage 'trian'" in line and "did you mean 'train'?" in line
    assert "fetch" in line and "evaluate" in line


def test_status_and_a_dry_run_refuse_what_a_run_refuses_in_the_same_line(tmp_path):
    """The paper profile before it is locked: run, run --dry-run and status stop on the same line."""
    bare = tmp_path / "repo"
    copy_study(bare, locks=False)
    lines = {
        " ".join(argv): one_line(graftbench(bare, *argv, "--profile", "paper"), 2)
        for argv in (["run"], ["run", "--dry-run"], ["status"])
    }
    assert len(set(lines.values())) == 1, lines
    assert "profile paper has" in lines["status"] and "no lock" in lines["status"]
    outside = "matrix.runs=[{protocol: P1, seed: [7]}]"  # seed 7 is not pre-registered
    refusals = {verb: one_line(graftbench(bare, verb, "--set", outside), 3) for verb in ("run", "status")}
    assert refusals["run"] == refusals["status"] and "seed=7 is not pre-registered" in refusals["run"], refusals


def test_unknown_profile_lists_the_profiles(repo):
    line = one_line(graftbench(repo, "dag", "--profile", "nope"), 2)
    assert "no profile named 'nope'" in line and "smoke" in line and "paper" in line


def test_set_with_a_wrong_type_names_the_field(repo):
    line = one_line(graftbench(repo, "status", "--set", "train.steps=many"), 2)
    assert "train.steps: must be an integer, got str 'many'" in line


def test_set_without_equals_names_the_flag(repo):
    line = one_line(graftbench(repo, "dag", "--set", "train.steps"), 2)
    assert line.startswith("graftbench: --set: ") and "KEY=VALUE" in line


def test_valid_set_is_accepted(repo):
    proc = graftbench(repo, "status", "--set", "train.steps=100", "--set", "train.optimizer.lr=1e-3")
    assert proc.returncode == 0, proc.stderr


def test_misspelt_profile_key_is_unknown_with_a_suggestion(repo):
    line = one_line(graftbench(repo, "status", "--profile", "stepz"), 2)
    assert "stepz.yaml: train.stepz: unknown key; did you mean 'steps'?" in line


def test_only_with_an_unknown_value(repo):
    line = one_line(graftbench(repo, "run", "--dry-run", "--only", "encoder=nonexistent"), 2)
    assert "--only" in line and "siglip_base" in line


@pytest.mark.parametrize("argv, profile", [(["--only", "results"], "smoke"), (["--profile", "paper"], "paper")])
def test_verify_results_before_any_run(repo, argv, profile):
    line = one_line(graftbench(repo, "verify", *argv), 1)
    assert "runs.jsonl" in line and f"run `graftbench run --profile {profile}` first" in line


# a results-log line as records.JoinedRow types it (made-up numbers: the checks stop before them)
ROW = json.loads(
    """{"backbone": "smolvla", "suite": "spatial", "encoder": "siglip_base", "seed": 42, "protocol": "P1",
    "val_mse": 0.07, "val_l1": 0.2, "val_mse_norm": 0.5, "val_l1_norm": 0.6, "n_windows": 10, "n_values": 70,
    "per_episode": {"3": {"sse": 0.7, "sae": 2.0, "n": 70}}, "trainable_params": 1000, "token_grid": null,
    "steps": 4, "compute_dtype": "fp32", "backbone_settings": {"compile_model": false}, "pretrained_tag": null, "hf_hub_id": null, "encoder_pretrained": false, "cache_key": "ab12",
    "commit": null, "describe": null, "dirty": null, "freeze_digest": "cd34", "exploratory": false,
    "profile": "smoke", "settings": {}, "environment": {}, "environment_digest": "ef56", "notes": {}}"""
)


def _results_log(tmp_path: Path, lines: list[str]) -> Path:
    """A results folder for profile smoke holding runs.jsonl with these lines (its own --results)."""
    log = tmp_path / "results" / "smoke" / "runs.jsonl"
    log.parent.mkdir(parents=True)
    log.write_text("".join(line + "\n" for line in lines))
    return log


def _at(repo: Path, results: Path, *argv: str) -> subprocess.CompletedProcess:
    """graftbench against the module's repository, an empty store of its own and these results."""
    places = ["--root", str(repo), "--store", str(results.parent / "store"), "--results", str(results)]
    proc = subprocess.run(
        [sys.executable, "-m", "graftbench.cli", *argv, *places], capture_output=True, text=True, timeout=120, cwd=repo
    )
    assert "Traceback" not in proc.stderr, proc.stderr
    return proc


def test_verify_results_with_a_log_but_no_fetched_data_says_which_store_and_what_to_run(tmp_path, repo):
    """Was a TypeError traceback (cli._results_rows read ref["key"] of a missing fetch ref)."""
    _results_log(tmp_path, [json.dumps(ROW)])
    line = one_line(_at(repo, tmp_path / "results", "verify", "--only", "results", "--profile", "smoke"), 1)
    assert str(tmp_path / "store") in line and "datasets.json" in line
    assert "run `graftbench run fetch --profile smoke` first" in line


@pytest.mark.parametrize(
    "argv",
    [
        ["verify", "--only", "results", "--profile", "smoke"],
        ["verify", "--only", "artifacts", "--profile", "smoke"],
        ["diff", "LOG", "LOG"],
    ],
    ids=["verify-results", "verify-artifacts", "diff"],
)
def test_a_results_log_cut_short_names_the_file_and_the_line(tmp_path, repo, argv, request):
    """Was a JSONDecodeError traceback: the last line of runs.jsonl cut off mid-row (a full disk, a killed copy)."""
    whole = json.dumps(ROW)
    log = _results_log(tmp_path, [whole, whole.replace("P1", "P2"), whole[: len(whole) // 2]])
    line = one_line(_at(repo, tmp_path / "results", *[str(log) if a == "LOG" else a for a in argv]), 2)
    assert f"{log}: line 3: not a JSON row" in line
    fix = {  # verify --only results reads typed rows (records.read_rows), the others the engine's reader
        "verify-results": "rerun `graftbench run evaluate` to rewrite the log from the store",
        "verify-artifacts": "`graftbench run evaluate --profile smoke` rewrites it from the store",
        "diff": "give a complete runs.jsonl written by `graftbench run`",
    }
    assert fix[request.node.callspec.id] in line


def test_the_results_row_of_these_tests_is_a_joined_row():
    from graftbench.records import JoinedRow

    JoinedRow.model_validate(ROW)


def test_verify_reads_the_released_numbers_of_the_root_in_use(tmp_path, repo):
    bare = tmp_path / "bare"
    bare.mkdir()
    for name in ("pipeline.yaml", "freeze.yaml"):
        shutil.copy(repo / name, bare / name)
    line = one_line(graftbench(bare, "verify", "--only", "claims"), 2)
    assert str(bare / "paper" / "released.yaml") in line and "file not found" in line


def test_inspect_an_unknown_cell(repo):
    line = one_line(graftbench(repo, "inspect", "backbone=nope,protocol=P9"), 2)
    assert "no evaluated run matches 'backbone=nope,protocol=P9'" in line and "graftbench status" in line


def test_inspect_a_cell_not_evaluated_yet(repo):
    line = one_line(graftbench(repo, "inspect", CELL), 1)
    assert "not been evaluated yet" in line and f"graftbench run evaluate --only {CELL}" in line


def test_hash_data_of_a_missing_folder(repo):
    line = one_line(graftbench(repo, "hash-data", str(repo / "no_such_dataset"), where=False), 2)
    assert "no_such_dataset: no such folder" in line


def test_hash_data_with_bad_extra_json(repo):
    line = one_line(graftbench(repo, "hash-data", str(repo / "paper"), "--extra", "{not json", where=False), 2)
    assert line.startswith("graftbench: --extra: not valid JSON")


def test_unusable_store_is_exit_4(repo):
    blocker = repo / "a_file"
    blocker.write_text("not a folder")
    proc = subprocess.run(
        [sys.executable, "-m", "graftbench.cli", "status", "--root", str(repo), "--store", str(blocker / "store")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert "Traceback" not in proc.stderr, proc.stderr
    assert "a_file" in one_line(proc, 4)


def test_usage_errors_stay_argparse(repo):
    proc = graftbench(repo, "run", "--workers", "0")
    assert proc.returncode == 2 and "usage:" in proc.stderr and "at least 1" in proc.stderr


# ---- main() on failures no input can provoke cheaply ---------------------------------------
@pytest.mark.parametrize(
    "exc, code, words",
    [
        (
            OSError(errno.ENOSPC, "No space left on device", "/store/objects/ab/out/x.bin"),
            4,
            ["/store/objects/ab/out/x.bin", "No space left on device", "free space or point --store elsewhere"],
        ),
        (PermissionError(errno.EACCES, "Permission denied", "/store/refs"), 4, ["/store/refs", "Permission denied"]),
        (KeyboardInterrupt(), 130, ["interrupted"]),
        (FreezeViolation("cell seed=7 is not pre-registered"), 3, ["seed=7"]),
        (StoreError("/store", "written by manifest format 1", "use a new store"), 4, ["manifest format 1"]),
        (GraftbenchError("first line\n  second line"), 1, ["first line; second line"]),
    ],
)
def test_main_prints_one_line_and_the_exit_code(monkeypatch, capsys, exc, code, words):
    def boom(args):
        raise exc

    monkeypatch.setattr(cli.parser, "cmd_dag", boom)
    assert cli.main(["dag"]) == code
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("graftbench: "), err
    for w in words:
        assert w in err


@pytest.mark.parametrize(
    "text, value",
    [
        ("train.steps=500", 500),
        ("train.optimizer.lr=1e-4", 1e-4),
        ("data.source=", None),
        ("x.betas=[0.9, 0.99]", [0.9, 0.99]),
        ("x.flag=true", True),
        ("x.name=a=b", "a=b"),
    ],
)
def test_set_values_are_yaml(text, value):
    assert cli.parse_sets([text]) == [(text.split("=", 1)[0], value)]


# ---- inspect_run's own errors --------------------------------------------------------------
def _mcap(path: Path, episodes=(3, 5)) -> Path:
    from graftbench.recipe import mcap_log

    preds = [
        {"window": i, "episode_index": e, "frame_index": i, "pred": [[0.1, 0.2]], "gt": [[0.0, 0.0]], "is_pad": [False]}
        for e in episodes
        for i in range(4)
    ]
    mcap_log.write(path, [1.0, 0.5], preds, fps=10)
    return path


@pytest.mark.parametrize("damage", ["truncated", "garbage", "empty", "missing"])
def test_a_damaged_mcap_is_one_store_error(tmp_path, damage):
    from graftbench.inspect_run import read_log

    path = _mcap(tmp_path / "run.mcap")
    data = path.read_bytes()
    if damage == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif damage == "garbage":
        path.write_bytes(b"not an mcap file" * 64)
    elif damage == "empty":
        path.write_bytes(b"")
    else:
        path.unlink()
    with pytest.raises(StoreError) as info:
        read_log(path, "/eval/prediction", CELL, f"graftbench run evaluate --only {CELL}")
    msg = str(info.value)
    assert str(path) in msg and CELL in msg and "recomputes it" in msg and "\n" not in msg


def _fake_ws(tmp_path: Path, evaluated: bool = True):
    """Just what find_run / write_rrd read of a Workspace: nodes, refs, manifests, verification."""
    key = "ab" * 32
    out = tmp_path / "objects" / key / "out"
    out.mkdir(parents=True)
    _mcap(out / "run.mcap")
    cell = dict(item.split("=") for item in CELL.split(","))
    cell["seed"] = int(cell["seed"])
    node = SimpleNamespace(
        cell=Cell(**cell), axes=cell, cell_id=CELL, label=f"evaluate[{CELL}]", stage=SimpleNamespace(name="evaluate")
    )
    store = SimpleNamespace(
        read_ref=lambda profile, stage, cell_id: {"key": key} if evaluated and stage == "evaluate" else None,
        manifest=lambda k: SimpleNamespace(key=k) if k == key else None,
        verify=lambda k: (True, ""),
        out_dir=lambda k: tmp_path / "objects" / k / "out",
        object_dir=lambda k: tmp_path / "objects" / k,
    )
    writers = {"run.mcap": "evaluate", "frames.json": "frames"}  # pipeline.yaml: the stage declaring each output
    return SimpleNamespace(
        nodes={"evaluate": [node]},
        store=store,
        profile=SimpleNamespace(name="smoke"),
        results_dir=tmp_path / "results",
        stage_writing=lambda output: SimpleNamespace(name=writers[output]),
        artifact_dir=lambda stage, cell_id=None: None,  # no frame cache
    )


def test_inspect_finds_a_cell_given_in_any_axis_order(tmp_path):
    from graftbench.inspect_run import find_run

    ws = _fake_ws(tmp_path)
    reordered = ",".join(reversed(CELL.split(",")))
    assert find_run(ws, reordered)[0].cell_id == CELL
    assert find_run(ws, f"evaluate[{CELL}]")[0].cell_id == CELL
    with pytest.raises(ConfigError):
        find_run(ws, "")


def test_inspect_an_episode_out_of_range(tmp_path):
    from graftbench.inspect_run import write_rrd

    with pytest.raises(ConfigError) as info:
        write_rrd(_fake_ws(tmp_path), CELL, 99, None)
    assert info.value.file == "--episode" and "3, 5" in info.value.fix


def test_inspect_a_corrupt_artifact(tmp_path):
    from graftbench.inspect_run import write_rrd

    ws = _fake_ws(tmp_path)
    ws.store.verify = lambda k: (False, "changed ['run.mcap']")
    with pytest.raises(StoreError, match="fails verification: changed"):
        write_rrd(ws, CELL, None, None)


# ---- trace, diff, export, run --heads ---------------------------------------------------------
def test_trace_before_any_run_is_one_line(repo):
    line = one_line(graftbench(repo, "trace"), 2)
    assert "no run of profile 'smoke'" in line and "graftbench run --profile smoke" in line


def test_diff_of_a_missing_results_log_is_one_line(repo):
    line = one_line(graftbench(repo, "diff", str(repo / "a.jsonl"), str(repo / "b.jsonl")), 2)
    assert "a.jsonl: results log not found" in line


def test_diff_of_a_store_without_the_profile_is_one_line(repo, tmp_path):
    (tmp_path / "objects").mkdir()
    line = one_line(graftbench(repo, "diff", str(tmp_path), str(tmp_path)), 2)
    assert "no artifacts of profile 'smoke' in this store" in line


def test_export_before_the_heads_are_trained_is_one_line(repo, tmp_path):
    line = one_line(graftbench(repo, "export", str(tmp_path / "bundle")), 2)
    assert "release node(s) are not fresh" in line and "graftbench run backbone train" in line


def test_run_with_a_folder_that_is_not_a_bundle_is_one_line(repo, tmp_path):
    line = one_line(graftbench(repo, "run", "evaluate", "--heads", str(tmp_path), "--only", f"{CELL}"), 2)
    assert "not a graftbench bundle" in line and "graftbench export" in line
