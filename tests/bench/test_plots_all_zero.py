"""A diagnostics plot with nothing to show (every count 0 on every run) says so on a plain 0..1 axis, instead of
an automatic tick such as 5.5×10⁻²; a plot with counts keeps its automatic axis."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from forestboard.evaluation import plots


def _axes(monkeypatch: pytest.MonkeyPatch, tmp_path: Path, value: int) -> Any:
    kept: list[Any] = []
    real = plots._save
    monkeypatch.setattr(plots, "_save", lambda fig, path: (kept.append(fig.axes[0]), real(fig, path))[1])
    row = {key: value for key, _ in plots.DIAGNOSTICS}
    assert plots.diagnostics({"factory": {"ours": [row, row], "greedy": [row]}}, tmp_path / "d.png") is not None
    return kept[0]


def test_an_all_zero_diagnostics_plot_says_so(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    ax = _axes(monkeypatch, tmp_path, 0)
    assert [t.get_text() for t in ax.get_yticklabels()] == ["0", "1"]
    assert any(t.get_text() == "0 on every run" for t in ax.texts)
    control = _axes(monkeypatch, tmp_path, 7)  # counts to show: no note, the axis reaches them
    assert not control.texts and control.get_ylim()[1] >= 7
