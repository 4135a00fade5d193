"""Dataset manifests: round trip, tamper detection, missing and extra files."""

from __future__ import annotations

import json
import shutil

import pytest

from graftbench.data import hashes
from graftbench.engine.hashing import sha256_file
from tests.conftest import ROOT, out_dir


@pytest.fixture
def dataset_copy(smoke, tmp_path):
    src = out_dir(smoke, "fetch") / "synthetic_object"
    dst = tmp_path / "synthetic_object"
    shutil.copytree(src, dst)
    return dst


def test_manifest_round_trip(dataset_copy, tmp_path):
    path = hashes.write_manifest(dataset_copy, tmp_path / "m.json", extra={"repo_id": "x/y", "revision": "r1"})
    doc = hashes.verify_against(dataset_copy, path)
    assert doc["repo_id"] == "x/y" and doc["revision"] == "r1"
    assert set(doc["files"]) == {
        "data/chunk-000/file-000.parquet",
        "meta/info.json",
        "meta/stats.json",
        "meta/tasks.parquet",
        "meta/episodes/chunk-000/file-000.parquet",
    }
    assert json.loads(path.read_text())["files"]["meta/info.json"]["sha256"] == sha256_file(
        dataset_copy / "meta/info.json"
    )


def test_committed_manifest_matches_the_fetched_copy(dataset_copy):
    hashes.verify_against(dataset_copy, ROOT / "data_hashes" / "synthetic_object.json")


def test_tampered_byte_is_named_with_both_digests(dataset_copy):
    target = dataset_copy / "data/chunk-000/file-000.parquet"
    expected = sha256_file(target)
    raw = bytearray(target.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    target.write_bytes(bytes(raw))
    with pytest.raises(hashes.DataIntegrityError) as err:
        hashes.verify_against(dataset_copy, ROOT / "data_hashes" / "synthetic_object.json")
    msg = str(err.value)
    assert "data/chunk-000/file-000.parquet" in msg and expected in msg and sha256_file(target) in msg


def test_truncated_file_is_caught(dataset_copy):
    target = dataset_copy / "meta/episodes/chunk-000/file-000.parquet"
    target.write_bytes(target.read_bytes()[:100])
    with pytest.raises(hashes.DataIntegrityError, match="file-000.parquet: sha256 .* \\(100 B\\)"):
        hashes.verify_against(dataset_copy, ROOT / "data_hashes" / "synthetic_object.json")


def test_missing_and_extra_files(dataset_copy, tmp_path):
    manifest = hashes.write_manifest(dataset_copy, tmp_path / "m.json")
    (dataset_copy / "meta" / "notes.txt").write_text("x")
    with pytest.raises(hashes.DataIntegrityError, match="meta/notes.txt: not listed"):
        hashes.verify_against(dataset_copy, manifest)
    (dataset_copy / "meta" / "notes.txt").unlink()
    (dataset_copy / "meta" / "stats.json").unlink()
    with pytest.raises(hashes.DataIntegrityError, match="meta/stats.json: missing"):
        hashes.verify_against(dataset_copy, manifest)


def test_missing_manifest_says_how_to_write_one(dataset_copy, tmp_path):
    with pytest.raises(hashes.DataIntegrityError, match="graftbench hash-data"):
        hashes.verify_against(dataset_copy, tmp_path / "absent.json")
