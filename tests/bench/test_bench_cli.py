"""`forestboard bench` as a user meets it: a tiny factory grid writes its ledgers, rows, tables and plots; the
summary is keyed by scenario then method; a re-run resumes instead of re-running; bad input is one line, exit 2."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from forestboard.cli import main
from forestboard.app.methods import METHODS

pytestmark = pytest.mark.timeout(180)

METHODS_UNDER_TEST = ["ours", *[m for m in sorted(METHODS) if m != "ours"][:1]]


@pytest.fixture(scope="module")
def grid(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("bench") / "out"
    code = main(["bench", "--scenarios", "factory", "--methods", ",".join(METHODS_UNDER_TEST), "--seeds", "42",
                 "--jobs", "2", "--out", str(out), "--quiet"])
    assert code == 0
    return out


def test_a_tiny_grid_writes_one_row_and_one_ledger_per_run(grid: Path) -> None:
    with (grid / "runs.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert sorted(r["method"] for r in rows) == sorted(METHODS_UNDER_TEST)
    for col in ("scenario", "seed", "method", "status", "raw_completion", "safe_completion", "invalid",
                "lock_violations", "duplicates", "abandoned", "disruption_events", "viol_per_100", "epochs",
                "candidate_evals", "decision_time_s", "t_verify", "t_ect", "t_repair", "t_decide", "head_hash",
                "state_digest"):
        assert col in rows[0], col
    assert all(r["status"] == "ok" and r["scenario"] == "factory" and r["seed"] == "42" for r in rows)
    assert all(len(r["head_hash"]) == 64 for r in rows)
    as_json = json.loads((grid / "runs.json").read_text())
    assert [(r["method"], r["head_hash"]) for r in as_json] == [(r["method"], r["head_hash"]) for r in rows]
    for m in METHODS_UNDER_TEST:
        assert (grid / "ledgers" / f"factory-s42-{m}.mcap").stat().st_size > 0


def test_the_tables_follow_the_paper_layout(grid: Path) -> None:
    md = (grid / "tables.md").read_text()
    assert ("| Method | Seeds | Safe compl. | Invalid | Lock viol. | Dup. | Viol./100 | Disr. ev. | Decision (s) "
            "| Proposal (s) |") in md
    assert "| Ours | 1 | 1.000 ± 0.000 | 0.0 ± 0.0 | 0.0 ± 0.0 | 0.0 ± 0.0 | 0.0 ± 0.0 | 0.0 ± 0.0 |" in md
    assert "Table 4" not in md  # no Medium/Large cell in this grid


def test_the_plots_are_pngs(grid: Path) -> None:
    for name in ("completion_raw_vs_safe.png", "diagnostics.png", "runtime_breakdown.png"):
        assert (grid / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_rerun_resumes_and_the_summary_is_keyed_by_scenario_then_method(
        grid: Path, capsys: pytest.CaptureFixture[str]) -> None:
    before = {p.name: p.stat().st_mtime_ns for p in (grid / "ledgers").glob("*.mcap")}
    code = main(["bench", "--scenarios", "factory", "--methods", ",".join(METHODS_UNDER_TEST), "--seeds", "42",
                 "--jobs", "1", "--out", str(grid), "--json"])
    assert code == 0
    captured = capsys.readouterr()
    assert f"{len(METHODS_UNDER_TEST)} of {len(METHODS_UNDER_TEST)} jobs already done" in captured.err
    assert {p.name: p.stat().st_mtime_ns for p in (grid / "ledgers").glob("*.mcap")} == before
    summary = json.loads(captured.out)
    assert list(summary) == ["factory", "claims"]
    assert {c["id"]: c["verdict"] for c in summary.pop("claims")}["ours-clean"] == "reproduced"
    assert sorted(summary["factory"]) == sorted(METHODS_UNDER_TEST)
    ours = summary["factory"]["ours"]
    assert ours["n"] == 1 and ours["failed"] == 0
    assert ours["safe_completion"] == 1.0 and ours["invalid"] == 0


def test_one_worker_runs_a_job_the_grid_lacks(grid: Path, tmp_path: Path) -> None:
    out = tmp_path / "one"
    assert main(["bench", "--scenarios", "factory", "--methods", "ours", "--seeds", "43", "--jobs", "1",
                 "--out", str(out), "--quiet"]) == 0
    rows = json.loads((out / "runs.json").read_text())
    assert [(r["seed"], r["method"], r["status"]) for r in rows] == [(43, "ours", "ok")]


@pytest.mark.parametrize("argv, needle", [
    (["--scenarios", "moon"], "unknown scenario 'moon'"),
    (["--methods", "ours,telepathy"], "unknown method 'telepathy'"),
    (["--seeds", "71-42"], "runs backwards"),
    (["--seeds", "x"], "'x' is not a seed"),
    (["--seeds", "-3"], "'-3' is not a seed"),
    (["--jobs", "0"], "--jobs must be at least 1"),
    (["--preset", "nope"], "unknown preset 'nope'"),
    (["--scheduler", "nowhere"], "neither an address like tcp://host:8786 nor a scheduler file"),
    (["--gate", "loose"], "unknown setting 'loose'"),
    (["--methods", "ours-gate-none"], "unknown method 'ours-gate-none'"),
    (["--timeout", "0"], "--timeout must be a positive number"),
    (["--retries", "-1"], "--retries must be 0 or more"),
])
def test_bad_input_is_one_line_and_exit_2(argv: list[str], needle: str, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "--out", str(tmp_path / "o"), *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err, err


def test_an_unwritable_out_is_one_line_and_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    assert main(["bench", "--out", str(blocker / "sub"), "--methods", "ours"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not writable" in err, err


def test_the_results_page_sets_the_grid_beside_the_paper(grid: Path, tmp_path: Path) -> None:
    page = tmp_path / "docs" / "results.md"
    page.parent.mkdir()
    assert main(["bench", "--scenarios", "factory", "--methods", ",".join(METHODS_UNDER_TEST), "--seeds", "42",
                 "--out", str(grid), "--results", str(page), "--quiet"]) == 0
    text = page.read_text()
    for needle in ("## Command", "## Machine", "cores:", "### Table 3 — factory validation", "## Against the paper",
                   "### The paper's claims, one by one", "- **reproduced** — ours has zero knowable invalid",
                   "- **not in this grid** — flat-BB shows duplicates", "paper 1.000 ± 0.000", "img/results/completion_raw_vs_safe.png", "<!-- notes:begin"):
        assert needle in text, needle
    assert str(grid) not in text and str(tmp_path) not in text
    assert (page.parent / "img" / "results" / "diagnostics.png").exists()
    # hand-written notes survive regeneration
    page.write_text(text.replace("(to be written after reading the numbers above)", "Hand-written reading."))
    assert main(["bench", "--scenarios", "factory", "--methods", ",".join(METHODS_UNDER_TEST), "--seeds", "42",
                 "--out", str(grid), "--results", str(page), "--quiet"]) == 0
    assert "Hand-written reading." in page.read_text()


def test_no_run_writes_the_outputs_from_the_done_jobs_only(grid: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "--scenarios", "factory", "--methods", "ours", "--seeds", "42,99", "--out", str(grid),
                 "--no-run", "--json"]) == 0
    captured = capsys.readouterr()
    assert "1 of 2 jobs of the grid are not done" in captured.err
    assert json.loads(captured.out)["factory"]["ours"]["n"] == 1
    assert not (grid / "ledgers" / "factory-s99-ours.mcap").exists()
