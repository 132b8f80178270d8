"""Which recordings the INPUTS of ``tyrewatch batch`` name, and their trucks."""

from __future__ import annotations

from pathlib import Path

import pytest

from tyrewatch.fleet.inputs import InputError, discover, is_recording_name, recording_suffix, truck_of


@pytest.fixture
def tree(tmp_path: Path) -> Path:
    for rel in ("fleet/TRK1/a.log", "fleet/TRK1/b.asc", "fleet/TRK1/truth.csv", "fleet/TRK1/.hidden.log",
                "fleet/TRK2/2026/c.BLF", "fleet/TRK2/d.mcap.gz", "fleet/TRK2/vehicle.toml",
                "fleet/.cache/e.log", "loose/TRK9_0105.log", "loose/notes.txt"):
        p = tmp_path / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text("x")
    return tmp_path


def names(found: list) -> list[str]:
    return [Path(r.source).name for r in found]


def test_folders_are_searched_for_recording_suffixes_only(tree: Path):
    found = discover([str(tree / "fleet")])
    assert names(found) == ["a.log", "b.asc", "c.BLF", "d.mcap.gz"]
    assert [r.truck for r in found] == ["TRK1", "TRK1", "2026", "TRK2"]
    assert all(Path(r.source).is_absolute() for r in found)


def test_globs_files_and_duplicates(tree: Path, monkeypatch: pytest.MonkeyPatch):
    monkeypatch.chdir(tree)
    found = discover(["fleet/*/*.log", "fleet/**/*.BLF", "fleet/TRK1/a.log", "loose/notes.txt", "fleet/TRK2"])
    assert names(found) == ["a.log", "c.BLF", "notes.txt", "d.mcap.gz"]  # named files kept as they are
    assert discover(["fleet/TRK*"])[0].truck == "TRK1"  # a glob of folders searches them


def test_truck_rules():
    assert truck_of("/data/fleet/TRK042/2026-01-05.log") == "TRK042"
    assert truck_of("/data/TRK042_2026-01-05.log", "name") == "TRK042"
    assert truck_of("/data/drive.log.gz", "name") == "drive"
    assert truck_of("s3://bucket/TRK7/x.blf") == "TRK7"
    assert truck_of("s3://bucket/x.blf") == "bucket"
    assert truck_of("/x.log") == "x"


def test_urls_through_fsspec(tree: Path):
    found = discover([f"file://{tree}/fleet/TRK1", f"file://{tree}/fleet/*/*.mcap.gz"])
    assert [r.source for r in found] == [f"file://{tree}/fleet/TRK1/a.log", f"file://{tree}/fleet/TRK1/b.asc",
                                         f"file://{tree}/fleet/TRK2/d.mcap.gz"]
    assert found[0].truck == "TRK1" and found[0].name == "a.log"


@pytest.mark.parametrize(("given", "message"), [
    ("missing.log", "missing.log: no such file or folder"),
    ("fleet/*.nothing", "fleet/*.nothing: matches nothing"),
    ("loose/*.txt", "loose/*.txt: matches no recording"),
    ("fleet/TRK2/2026/..", None),
    ("nosuch://x/y.log", "nosuch://x/y.log: Protocol not known: nosuch"),
])
def test_inputs_that_name_no_recording(tree: Path, monkeypatch: pytest.MonkeyPatch, given: str,
                                       message: str | None):
    monkeypatch.chdir(tree)
    (tree / "empty").mkdir()
    if message is None:
        assert names(discover([given])) == ["c.BLF", "d.mcap.gz"]
        with pytest.raises(InputError, match="empty: no recording in this folder"):
            discover(["empty"])
        return
    with pytest.raises(InputError) as exc:
        discover([given])
    assert str(exc.value).startswith(message)


def test_suffixes():
    assert is_recording_name("a.LOG.gz") and is_recording_name("x.y.mcap") and not is_recording_name("a.gz")
    assert not is_recording_name("truth.csv") and recording_suffix("D.Log.GZ") == ".log.gz"
    assert recording_suffix("x.y.blf") == ".blf" and recording_suffix("noext") == ""
