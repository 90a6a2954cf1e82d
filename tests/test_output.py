"""lanekeep.study.output.staged: an output folder written completely or left as it was."""

from __future__ import annotations

import pytest

from lanekeep.study.output import staged


def _tree(folder):
    return {str(p.relative_to(folder)): (p.read_text() if p.is_file() else None)
            for p in sorted(folder.rglob("*"))}


def test_success_moves_everything_and_replaces_same_names(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "old.txt").write_text("old")
    (out / "sub").mkdir()
    (out / "sub" / "stale.txt").write_text("stale")
    (out / "a.txt").write_text("previous")
    with staged(out) as st:
        assert st.parent == out and st.name.startswith(".lanekeep-staging-")
        (st / "a.txt").write_text("new")
        (st / "sub").mkdir()
        (st / "sub" / "b.txt").write_text("b")
    assert _tree(out) == {"a.txt": "new", "old.txt": "old", "sub": None, "sub/b.txt": "b"}


@pytest.mark.parametrize("exc", [ValueError("refused"), KeyboardInterrupt()])
def test_a_failure_leaves_an_existing_folder_as_it_was(tmp_path, exc):
    out = tmp_path / "out"
    out.mkdir()
    (out / "a.txt").write_text("mine")
    before = _tree(out)
    with pytest.raises(type(exc)), staged(out) as st:
        (st / "a.txt").write_text("half")
        (st / "b.txt").write_text("half")
        raise exc
    assert _tree(out) == before


def test_a_failure_removes_the_folders_it_created(tmp_path):
    out = tmp_path / "x" / "y" / "out"
    with pytest.raises(ValueError), staged(out) as st:
        (st / "a.txt").write_text("half")
        raise ValueError("refused")
    assert list(tmp_path.iterdir()) == []


def test_an_output_path_that_is_a_file_is_refused(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(NotADirectoryError), staged(f):
        pass
    assert f.read_text() == "x"
