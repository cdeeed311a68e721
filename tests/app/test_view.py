"""``softhand view`` refuses what is not a recording before it starts any viewer."""

from __future__ import annotations

from softhand.cli import main


def test_missing_and_foreign_files_exit_2_naming_the_file(tmp_path, capsys):
    missing = tmp_path / "absent.rrd"
    assert main(["view", str(missing)]) == 2
    assert str(missing) in capsys.readouterr().err
    foreign = tmp_path / "notes.rrd"
    foreign.write_text("not a recording")
    assert main(["view", str(foreign)]) == 2
    assert "not a rerun recording" in capsys.readouterr().err
