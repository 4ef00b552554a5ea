"""The named studies (``safl study``): rows from the one metrics path, files written, the
stability criterion able to say 'unstable'."""

import json

import pytest
from safl.analysis.studies.named import STUDIES, run_named_study

from safl import cli


def test_stability_study_rows_and_files(tmp_path, capsys):
    rows, table = run_named_study(
        "stability", tmp_path, duration=1.0, controllers=("pd",), periods=(1e-3, 0.03), delays=(0,)
    )
    progress = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("[")]
    assert [ln.split(",")[0] for ln in progress] == ["[1/3", "[2/3", "[3/3"] and "s left]" in progress[0]
    assert [(r["period_s"], r["delay_samples"]) for r in rows] == [(0.0, 0), (1e-3, 0), (0.03, 0)]
    lines = (tmp_path / "rows.jsonl").read_text().splitlines()
    assert [json.loads(ln)["period_s"] for ln in lines] == [0.0, 1e-3, 0.03]  # strict JSON, one per row
    assert table.exists() and "| pd | T = 1 ms, delay 0 |" in table.read_text()
    ref, fast, slow = rows
    assert ref["stable"] and fast["stable"]
    assert fast["int_e2"] == pytest.approx(ref["int_e2"], rel=0.05)
    # negative control: a 30 ms zero-order hold is far beyond the loop's bandwidth (fastest
    # closed-loop mode ~ -1000 1/s) and must not be called stable
    assert not slow["stable"]


def test_unknown_study_and_bad_cli_arguments(tmp_path, capsys):
    with pytest.raises(ValueError, match="study: expected one of"):
        run_named_study("bogus", tmp_path)
    assert set(STUDIES) == {"stability", "sim-to-real", "robustness", "engines"}
    assert cli.main(["study", "robustness", "--periods", "1e-3", "--out", str(tmp_path / "x")]) == 2
    assert "--periods / --delays: only for the 'stability' study" in capsys.readouterr().err
    assert cli.main(["study", "stability", "--controllers", "afl,nope", "--out", str(tmp_path / "y")]) == 2
    assert "--controllers: unknown ['nope']" in capsys.readouterr().err
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()
