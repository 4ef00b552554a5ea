"""``safl reproduce`` on a shortened duration: every output is written and consistent.

The oracle for the table's numbers is an independent ``simulate`` of the same scenario
(the table must report exactly what a single run gives), and the paper's Table II values
typed in here from the paper.
"""

import csv
import io
import math
import re
from contextlib import redirect_stdout

import numpy as np
import pytest
from safl.analysis.runs.simulation import simulate
from safl.analysis.studies.reproduce import ROWS, RunRecord, reproduce, summarize
from safl.models.scenarios.io import load_scenario

from safl.cli import main as cli_main

#: one worker runs this module: its module fixture (a short `safl reproduce`, 11 s) once, not in
#: each worker (`--dist loadgroup` in pyproject.toml)
pytestmark = pytest.mark.xdist_group("reproduce")

PAPER = {
    1: (0.0870, 5.758e3),
    2: (0.3315, 5.811e3),
    3: (0.5828, 1.399e4),
    4: (0.5423, 4.183e3),
    5: (1.2020, 4.250e3),
    6: (0.6859, 7.285e3),
}
FIGURES = [
    "fig2_known_error.png",
    "fig3_known_torque.png",
    "fig4_uncertain_error.png",
    "fig5_uncertain_torque.png",
    "fig6_link_lengths.png",
    "fig6_link_lengths_pe.png",
    "fig7_membership.png",
]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    """``safl reproduce --duration 2``: the output folder, the exit code and what it printed."""
    out = tmp_path_factory.mktemp("repro")
    buf = io.StringIO()
    with redirect_stdout(buf):
        rc = cli_main(["reproduce", "--out", str(out), "--duration", "2", "--seeds", "1"])
    return out, rc, buf.getvalue()


def test_reproduce_writes_every_output(short_run, capsys):
    out, rc, _ = short_run
    assert rc == 0
    for name in ["table2.csv", "table2.md", "runs.csv", "index.md"] + FIGURES:
        path = out / name
        assert path.exists() and path.stat().st_size > 0, name
    for name in FIGURES:
        assert (out / name).read_bytes()[:8] == PNG_MAGIC, name
    index = (out / "index.md").read_text()
    for name in FIGURES:
        assert f"]({name})" in index, name
    # negative control: a figure that was not written is not referenced
    assert "](fig8" not in index


def test_index_has_orderings_fig6_captions_and_replays(short_run):
    """The paper-ordering lines (12: 3 pairs x 2 figures x 2 cases), Fig. 6 captions stating the
    measured excitation, and one Meshcat replay per Jacobian case, linked."""
    out, _, _ = short_run
    index = (out / "index.md").read_text()
    orderings = [ln for ln in index.splitlines() if ln.startswith("- ") and "reproduced:" in ln]
    assert len(orderings) == 12 and all(" of 1 seeds" in ln for ln in orderings)
    captions = [ln for ln in index.splitlines() if ln.startswith("*Fig. 6 (")]
    assert len(captions) == 2 and all("lambda_min(int W_J^T W_J dt) =" in c for c in captions)
    assert any("uncertain-jacobian-pe" in c for c in captions)
    for name in ("known-jacobian", "uncertain-jacobian"):
        replay = out / f"replay-{name}.html"
        assert replay.stat().st_size > 10_000 and f"](replay-{name}.html)" in index
    assert "](replay-redundant.html)" not in index  # negative control: no replay that was not written


def test_table_has_the_rows_columns_and_paper_values(short_run):
    out, _, _ = short_run
    with open(out / "table2.csv") as f:
        rows = list(csv.DictReader(f))
    assert {"row", "jacobian", "controller", "int_e2", "int_tau2", "paper_int_e2", "paper_int_tau2"} <= set(rows[0])
    assert [int(r["row"]) for r in rows] == [s.row for s in ROWS]
    by_row = {int(r["row"]): r for r in rows}
    expected = {
        1: ("known", "afl"),
        2: ("known", "nn"),
        3: ("known", "afl-fixed"),
        4: ("uncertain", "afl"),
        5: ("uncertain", "nn"),
        6: ("uncertain", "afl-fixed"),
    }
    for k, (jac, ctrl) in expected.items():
        assert (by_row[k]["jacobian"], by_row[k]["controller"]) == (jac, ctrl)
        assert float(by_row[k]["paper_int_e2"]) == PAPER[k][0]
        assert float(by_row[k]["paper_int_tau2"]) == PAPER[k][1]
    assert "K_a = diag{55, 22}" in by_row[2]["gains"] and "K_b = diag{65, 26}" in by_row[5]["gains"]
    assert by_row[8]["gains"].startswith("matched") and by_row[11]["gains"].startswith("matched")
    extras = {by_row[k]["controller"] for k in by_row if k > 6}
    assert {"afl-fixed-fair", "nn", "pd", "computed-torque"} <= extras
    for k in by_row:
        if k > 6:
            assert by_row[k]["paper_int_e2"] == ""  # no paper value beside extra rows
        assert math.isfinite(float(by_row[k]["int_e2"])) and float(by_row[k]["int_tau2"]) > 0
    md = (out / "table2.md").read_text()
    assert "0.087" in md and "1.202" in md and "1.399e+04" in md and "Rankings" in md


def test_table_reports_what_a_single_run_gives(short_run):
    """Row 1 against an independent simulate() of the same scenario and seed: the same
    numbers, bit for bit (the csv holds them as repr)."""
    out, _, _ = short_run
    with open(out / "table2.csv") as f:
        row1 = next(csv.DictReader(f))
    sc = load_scenario("known-jacobian")
    sc.duration_s = 2.0
    res = simulate(sc)
    assert (float(row1["int_e2"]), float(row1["int_tau2"])) == (res.int_e2, res.int_tau2)
    # its int_tau_minus_g2 is the metered run's (effort_beyond_gravity: true), whose steps differ
    sc.effort_beyond_gravity = True
    metered = simulate(sc)
    assert float(row1["int_tau_minus_g2"]) == metered.int_tau_minus_g2
    assert metered.int_e2 != res.int_e2  # negative control: the metered run is not row 1's
    # negative control: a different seed changes the AFL's int_e2
    sc.seed, sc.effort_beyond_gravity = 1, False
    assert simulate(sc).int_e2 != pytest.approx(float(row1["int_e2"]), rel=1e-6)
    # the effort-matched rows are matched on the effort beyond gravity of their AFL rows: either
    # within 2 % of it, or -- when no scale in the bracket reaches it (measured over 60 s for row 8:
    # the NN's least effort beyond gravity, 0.00484 at K = 2.5 K_r, is 13 % above the AFL's) -- a
    # "no match" whose achieved range excludes the target, reported at the closest scale
    with open(out / "runs.csv") as f:
        runs = {int(r["row"]): r for r in csv.DictReader(f)}
    for row, afl_row in ((8, 1), (11, 4)):
        m = runs[row]["match"]
        target = float(runs[afl_row]["int_tau_minus_g2"])
        assert f"target {target:.6g}" in m, m
        value = float(runs[row]["int_tau_minus_g2"])
        if m.startswith("matched at K"):
            assert abs(value / target - 1) <= 0.02
        else:
            lo, hi = (float(v) for v in re.search(r"in \[([^,]+), ([^\]]+)\], target", m).groups())
            assert m.startswith("no match") and not lo <= target <= hi, m
            assert lo <= value <= hi


def test_rows_of_committed_scenarios_are_what_simulate_gives(short_run):
    """Every row that runs a committed scenario with only its controller changed (gains K_r or
    alpha: ``safl simulate --scenario S --controller C``) reports that run's int_e2, int_tau2
    and e_final_norm, bit for bit (runs.csv holds them as repr)."""
    out, _, _ = short_run
    with open(out / "runs.csv") as f:
        runs = {int(r["row"]): r for r in csv.DictReader(f)}
    checked = 0
    for spec in ROWS:
        if spec.gains not in ("K_r", "alpha"):
            continue
        sc = load_scenario(spec.scenario_name)
        sc.controller, sc.duration_s = spec.controller, 2.0
        res = simulate(sc)
        row = runs[spec.row]
        got = tuple(float(row[k]) for k in ("int_e2", "int_tau2", "e_final_norm"))
        assert got == (res.int_e2, res.int_tau2, float(np.linalg.norm(res.e_final))), spec.row
        checked += 1
    assert checked == 9
    # negative control: the paper's K_a (row 2) is not the scenario's K_r, so a simulate with
    # the scenario's gains does not give row 2
    sc = load_scenario("known-jacobian")
    sc.controller, sc.duration_s = "nn", 2.0
    assert simulate(sc).int_e2 != float(runs[2]["int_e2"])


def test_reproduce_prints_the_orderings_and_where_the_files_are(short_run):
    """The terminal gets the summary lines (one per paper comparison, as in index.md) and
    where the files are; the table itself is in the files, not on the terminal."""
    out, _, printed = short_run
    lines = printed.strip().splitlines()
    assert lines[0] == f"Table II: {len(ROWS)} rows x 1 seed(s), 2 s per run; the paper's orderings:"
    index = (out / "index.md").read_text().splitlines()
    orderings = [ln for ln in index if ln.startswith("- ") and "reproduced:" in ln]
    assert len(orderings) == 12 and lines[1:-1] == orderings
    assert lines[-1].startswith(f"wrote {out / 'index.md'} ") and str(out) in lines[-1]
    # negative control: the table's header row is in table2.md, and not printed
    header = next(ln for ln in (out / "table2.md").read_text().splitlines() if ln.startswith("| row |"))
    assert header not in printed


def test_effort_matched_rows_say_what_the_search_found(short_run):
    """The note of rows 8 and 11 in table2.csv agrees with the effort-matching result of
    runs.csv: 'k/N seeds' with k the seeds whose search matched, 'within 2 %', and the
    'no s in [0.25, 4]' clause exactly when some seed did not match."""
    out, _, _ = short_run
    with open(out / "table2.csv") as f:
        notes = {int(r["row"]): r["note"] for r in csv.DictReader(f)}
    with open(out / "runs.csv") as f:
        runs = list(csv.DictReader(f))
    for row, afl_row in ((8, 1), (11, 4)):
        matches = [r["match"] for r in runs if int(r["row"]) == row]
        k = sum(m.startswith("matched at K") for m in matches)
        note = notes[row]
        assert f"effort-matched to row {afl_row}" in note and f"{k}/{len(matches)} seeds" in note
        assert "within 2 %" in note and ("no s in [0.25, 4]" in note) == (k < len(matches)), (note, matches)
        # negative control: the note typed in before claimed a match whatever the search found
        assert note != f"beyond the paper: K = s K_r with int_tau_minus_g2 within 2 % of row {afl_row}"


def test_seed_statistics_are_mean_and_sample_std():
    recs = [
        RunRecord(
            row=1,
            seed=s,
            K_r=[50, 20],
            int_e2=v,
            int_tau2=10.0 + s,
            e_final_norm=0.0,
            max_e_after_10s=0.0,
            wall_time_s=0.0,
        )
        for s, v in enumerate([1.0, 2.0, 4.0])
    ]
    recs.append(
        RunRecord(
            row=1,
            seed=3,
            K_r=[50, 20],
            int_e2=math.nan,
            int_tau2=math.nan,
            e_final_norm=math.nan,
            max_e_after_10s=math.nan,
            wall_time_s=0.0,
            status="diverged: test",
        )
    )
    row = summarize(recs, ROWS[:1])[0]
    assert row["int_e2"] == pytest.approx(7.0 / 3.0)
    assert row["int_e2_std"] == pytest.approx(np.std([1.0, 2.0, 4.0], ddof=1))
    assert (row["n_seeds"], row["n_ok"]) == (4, 3)  # a diverged seed is counted, not averaged
    # negative control: the population std (ddof 0) is not what is reported
    assert row["int_e2_std"] != pytest.approx(np.std([1.0, 2.0, 4.0]))


def test_reproduce_rejects_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="seeds"):
        reproduce(tmp_path, seeds=0)
    with pytest.raises(ValueError, match="duration"):
        reproduce(tmp_path, duration=-1.0)
    assert cli_main(["reproduce", "--out", str(tmp_path), "--seeds", "0"]) == 2
    assert not (tmp_path / "table2.csv").exists()
