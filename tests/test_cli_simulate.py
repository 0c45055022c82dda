"""`tipdrake simulate` refuses bad input at once, in one line, before simulating anything."""

from __future__ import annotations

import pytest

from tipdrake.cli import main


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--object", "nosuch"], "--object nosuch: use one of"),
        (["--object", "box", "--eta", "1.5"], "--eta 1.5: must be between 0 and 1"),
        (["--object", "box", "--out", "/dev/null/run"], "--out /dev/null/run: cannot write"),
    ],
)
def test_bad_input_exits_2_with_one_line_and_no_simulation(extra, message, capsys):
    assert main(["simulate", *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err
    assert "simulating" not in err


def test_out_that_is_a_file_is_refused_and_left_alone(tmp_path, capsys):
    target = tmp_path / "results"
    target.write_text("keep me")
    assert main(["simulate", "--object", "box", "--out", str(target)]) == 2
    assert "exists and is not a directory" in capsys.readouterr().err
    assert target.read_text() == "keep me"
