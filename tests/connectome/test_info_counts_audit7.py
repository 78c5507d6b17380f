"""``worminator info`` on a c302 network: the file line's counts add up for a reader
(seventh-session audit). "3363 connections (chemical 2279, electrical 1084, inhibitory 200),
merged into 3388 edges" read as if inhibitory were a fourth kind and as if merging made
more edges; the line now says inhibitory ones are among the others and that an electrical
connection is an edge each way."""

from __future__ import annotations

from pathlib import Path

from worminator.cli import main

DATA = Path(__file__).parent / "data" / "c302"


def _file_line(capsys, name: str) -> str:
    assert main(["info", str(DATA / name)]) == 0
    return next(line for line in capsys.readouterr().out.splitlines() if line.strip().startswith("file:"))


def test_the_file_line_says_what_inhibitory_and_electrical_counts_mean(capsys):
    line = _file_line(capsys, "c302_B_Oscillator.net.nml")
    assert "55 connections (chemical 31, electrical 24, inhibitory 6), merged into 55 edges" in line, line
    assert "inhibitory: of negative sign, among the others" in line, line
    assert "a gap junction is an edge each way" in line, line
    line = _file_line(capsys, "c302_A_Oscillator.net.nml")  # no electrical connection: not said
    assert "each way" not in line and "inhibitory: of negative sign" in line, line
