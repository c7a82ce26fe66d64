"""The figure scripts' shared skeleton (granjax.figure_script)."""

from __future__ import annotations

import pytest

from granjax.figure_script import figure_main


def test_flags_reach_draw_by_name_and_the_document_is_printed(tmp_path, capsys):
    seen = {}

    def draw(run, out, min_strain):
        seen.update(run=run, out=out, min_strain=min_strain)
        return {"distance": float("nan")}

    argv = ["--run", "RUN", "--out", str(tmp_path), "--min-strain", "0.2"]
    doc = figure_main("table", "Title line.\n\nMore.", draw, analyse=None, argv=argv,
                      arguments=[("--min-strain", {"type": float, "default": 0.16})])
    assert doc == {"distance": pytest.approx(float("nan"), nan_ok=True)}
    assert seen == {"run": "RUN", "out": tmp_path / "table", "min_strain": 0.2}
    printed = capsys.readouterr().out
    assert '"distance": null' in printed  # JSON has no NaN
    assert printed.endswith(f"wrote {tmp_path / 'table'}\n")
    figure_main("table", "Title.", lambda run, out, min_strain: {}, analyse=None,
                summary=lambda d: "custom", argv=["--run", "RUN"],
                arguments=[("--min-strain", {"type": float, "default": 0.16})])
    assert capsys.readouterr().out.startswith("custom\nwrote results/table")


def test_bad_analysis_mode_is_refused():
    with pytest.raises(ValueError, match="analyse must be"):
        figure_main("x", "Title.", lambda run, out: {}, analyse="everything", argv=["--run", "R"])
