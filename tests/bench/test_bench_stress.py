"""`bench --stress ... --hazards ...`: the grid crosses stress levels and hazard modes; cells are named
"<scenario>@<s>" and "<scenario>:sensed"; ledger and row names carry stress and mode only when they are not the
defaults (so an earlier output folder still resumes); the stress-sweep plot appears once the grid holds more than
one stress level; the paper preset holds the main comparison in both modes and a factory stress sweep."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from forestboard.evaluation import grid as bench
from forestboard.cli import main
from forestboard.app.methods import METHODS

pytestmark = pytest.mark.timeout(300)


@pytest.fixture(scope="module")
def swept(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, dict[str, dict[str, float]]]]:
    out = tmp_path_factory.mktemp("bench") / "out"
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["bench", "--scenarios", "factory", "--methods", "ours,greedy", "--seeds", "42",
                     "--stress", "0,1", "--hazards", "declared,sensed", "--jobs", "2", "--out", str(out), "--quiet",
                     "--json"])
    assert code == 0
    return out, json.loads(buf.getvalue())


def test_cells_are_named_by_stress_and_hazard_mode(swept: tuple[Path, dict]) -> None:  # type: ignore[type-arg]
    _, summary = swept
    assert "claims" in summary  # the paper's claims sit beside the cells
    summary = {k: v for k, v in summary.items() if k != "claims"}
    assert list(summary) == ["factory", "factory:sensed", "factory@1", "factory@1:sensed"]
    assert all(sorted(summary[c]) == ["greedy", "ours"] and summary[c]["ours"]["n"] == 1 for c in summary)
    assert summary["factory"]["ours"]["invalid_knowable"] == 0


def test_names_carry_stress_and_mode_only_when_not_the_defaults(swept: tuple[Path, dict]) -> None:  # type: ignore[type-arg]
    out, _ = swept
    names = sorted(p.name for p in (out / "ledgers").glob("*.mcap"))
    assert "factory-s42-ours.mcap" in names and "factory-s42-ours-sensed.mcap" in names
    assert "factory-s42-ours-x1.mcap" in names and "factory-s42-ours-x1-sensed.mcap" in names
    rows = {bench.row_cell(r) + "/" + r["method"]: r for r in json.loads((out / "runs.json").read_text())}
    assert rows["factory/ours"]["stress"] == 0.0 and "hazards" not in rows["factory/ours"]  # as earlier rows
    assert (rows["factory@1:sensed/ours"]["stress"], rows["factory@1:sensed/ours"]["hazards"]) == (1.0, "sensed")


def test_the_sweep_plot_and_the_tables_hold_every_cell(swept: tuple[Path, dict]) -> None:  # type: ignore[type-arg]
    out, _ = swept
    assert (out / "stress_sweep.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    md = (out / "tables.md").read_text()
    assert "| Cell | Method |" in md and "| Factory @ 1, sensed | Ours |" in md


def test_an_earlier_default_grid_still_resumes(tmp_path: Path) -> None:
    job = bench.Job("factory", "ours", 42)
    assert job.key == "factory-s42-ours" and job.row() == {"scenario": "factory", "seed": 42, "method": "ours"}
    assert bench.Job("medium", "ours", 42, 0.5, "sensed").cell == "medium@0.5:sensed"
    assert bench.split_cell("medium@0.5:sensed") == ("medium", 0.5, "sensed")


@pytest.mark.parametrize("argv, needle", [
    (["--stress", "2"], "--stress: 2 is not in [0, 1]"),
    (["--stress", "a"], "--stress: 'a' is not a number"),
    (["--hazards", "guessed"], "--hazards: 'guessed'"),
    (["--preset", "ci", "--stress", "0.5"], "--preset replaces"),
])
def test_bad_stress_or_hazards_is_one_line(argv: list[str], needle: str, tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "--out", str(tmp_path / "o"), *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err, err


def test_the_paper_preset_holds_both_modes_and_a_factory_stress_sweep() -> None:
    jobs, missing = bench.preset_grid("paper", list(METHODS))
    assert not missing
    cells = {(j.cell, j.method) for j in jobs}
    for m in bench.PAPER_BASELINES:
        for c in ("medium", "medium:sensed", "large", "large:sensed"):
            assert (c, m) in cells
        for x in ("factory", "factory@0.25", "factory@0.5", "factory@0.75", "factory@1"):
            assert (x, m) in cells
    for m in bench.NOISY_METHODS:  # what the verifier stops, on Medium and Large
        assert ("medium", m) in cells and ("large", m) in cells
    seeds = {c: {j.seed for j in jobs if j.cell == c and j.method == "ours"} for c in ("medium", "large")}
    assert seeds["medium"] == seeds["large"] == set(range(42, 72))  # the paper's 30 seeds on both scales
    for m in bench.ABLATION_SET:  # the ablations on Large too
        assert {j.seed for j in jobs if j.cell == "large" and j.method == m} == set(range(42, 72))
    for c in ("medium", "large"):  # and the baselines under each gate setting
        assert {j.method for j in jobs if j.cell == c and "-gate-" in j.method} == {
            f"{b}-gate-{g}" for b in ("dart-dag", "lip-lp", "greedy", "random") for g in ("instant", "none")}
    assert len(jobs) == 1966  # the count written in forestboard.evaluation.grid._paper_blocks
    quick, _ = bench.preset_grid("stress-quick", list(METHODS))
    assert len(quick) == 60 and {j.scenario for j in quick} == {"factory"}
