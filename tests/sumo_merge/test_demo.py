"""The README's main job (the scripted-driver demo) end to end on real SUMO."""

from __future__ import annotations

from sumo_merge import read_fcd
from sumo_merge.demo import main


def test_demo_writes_fcd_csv_png_and_a_summary(tmp_path, capsys):
    assert main(["--out-dir", str(tmp_path), "--episodes", "2", "--seed", "3"]) == 0
    out = capsys.readouterr().out
    assert "finish rate" in out and out.count("\n") >= 4
    for name in ("demo.fcd.xml", "demo_fcd.csv", "demo_time_space.png"):
        assert (tmp_path / name).stat().st_size > 0
    assert (tmp_path / "demo_time_space.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    df = read_fcd(tmp_path / "demo.fcd.xml")
    assert sorted(df["episode"].dropna().unique().tolist()) == [0, 1]
