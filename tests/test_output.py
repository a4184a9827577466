"""Output transactions (`hgdctl.core.output`): declared outputs are checked first, staged, then committed or removed."""

from __future__ import annotations

from pathlib import Path

import pytest

from hgdctl.core.output import OutputError, atomic_write, declare, discard, place, protect, transaction


def _files(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


def test_a_committed_transaction_moves_every_staged_file_into_place(tmp_path: Path) -> None:
    with transaction():
        declare(tmp_path / "out", "--out", folder=True)
        atomic_write(tmp_path / "out" / "sub" / "a.txt", "a")
        assert not (tmp_path / "out" / "sub" / "a.txt").exists()  # staged under a temporary name until the end
        src = tmp_path / "built.bin"
        src.write_bytes(b"b")
        place(src, tmp_path / "out" / "b.bin")
    assert (tmp_path / "out" / "sub" / "a.txt").read_text() == "a"
    assert (tmp_path / "out" / "b.bin").read_bytes() == b"b"
    assert _files(tmp_path) == ["out", "out/b.bin", "out/sub", "out/sub/a.txt"]  # no temporary left


def test_a_failed_transaction_leaves_nothing_not_even_folders(tmp_path: Path) -> None:
    with pytest.raises(RuntimeError), transaction():
        declare(tmp_path / "new" / "deep", "--out", folder=True)
        declare(tmp_path / "m.json", "--json")
        atomic_write(tmp_path / "new" / "deep" / "x.png", b"png")
        atomic_write(tmp_path / "m.json", "{}")
        raise RuntimeError("the computation failed")
    assert _files(tmp_path) == []


def test_writes_outside_the_declared_outputs_are_immediate(tmp_path: Path) -> None:
    with pytest.raises(RuntimeError), transaction():
        declare(tmp_path / "out", "--out", folder=True)
        atomic_write(tmp_path / "scratch.txt", "x")  # not an output of the command: a temporary file
        raise RuntimeError
    assert _files(tmp_path) == ["scratch.txt"]


def test_discard_drops_what_was_staged(tmp_path: Path) -> None:
    with transaction():
        declare(tmp_path / "out", "-o", folder=True)
        atomic_write(tmp_path / "out" / "a.c", "int x;")
        discard()
    assert _files(tmp_path) == []


def test_an_input_is_protected_unless_forced(tmp_path: Path) -> None:
    design = tmp_path / "d.toml"
    design.write_text("name = 'd'\n")
    with pytest.raises(OutputError, match=r"--json: .*d.toml: is the input design file; .* --force"), transaction():
        declare(design, "--json")
        protect(design, "input design file")
    with pytest.raises(OutputError, match="is the input design file"), transaction():
        protect(design, "input design file")
        declare(tmp_path, "-o", folder=True)
        atomic_write(design, "overwritten")  # inside a declared folder: caught when staged
    assert design.read_text() == "name = 'd'\n"
    with transaction(force=True):
        protect(design, "input design file")
        declare(design, "--json")
        atomic_write(design, "{}")
    assert design.read_text() == "{}"


@pytest.mark.parametrize(
    ("path", "folder", "message"),
    [
        ("{t}", False, "is a folder; name a file"),
        ("{t}/f.txt", True, "is a file, not a folder"),
        ("{t}/f.txt/x.json", False, "f.txt is a file, not a folder"),
        ("/proc/hgdctl-test/x.json", False, "cannot write in /proc"),
    ],
)
def test_declared_paths_are_checked_before_anything_runs(tmp_path: Path, path: str, folder: bool, message: str) -> None:
    (tmp_path / "f.txt").write_text("x")
    before = _files(tmp_path)
    with pytest.raises(OutputError, match=message):
        declare(path.format(t=tmp_path), "--out", folder=folder)
    assert _files(tmp_path) == before  # the writability probe leaves nothing
