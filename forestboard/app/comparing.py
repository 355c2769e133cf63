"""`forestboard compare A B`: two verified ledgers read side by side (replay.compare holds the definitions), and
with a picture path the two missions drawn one above the other with the fork point marked
(forestboard.view.render.pair_png). Both files are verified first; a damaged one is one line and exit 3."""

from __future__ import annotations

from typing import Any

from forestboard.app.ledgerio import answerable, load_view, open_for_reading
from forestboard.errors import UserError
from replay.compare import compare, read_side
from replay.errors import ReplayError


def compare_files(a: str, b: str, png: str | None = None) -> dict[str, Any]:
    """The comparison of the ledgers at `a` and `b` (and the picture at `png` when given)."""
    if png is not None and not png.lower().endswith(".png"):
        raise UserError(f"--png {png}: the picture is a .png file")
    sides = []
    for path in (a, b):
        store, rec = open_for_reading(path)
        with store:
            answerable(path, rec, None)
            try:
                sides.append(read_side(store))
            except ReplayError as err:
                raise UserError(f"{path}: {err}") from None
    try:
        out = compare(*sides)
    except ReplayError as err:
        raise UserError(str(err)) from None
    out["ledgers"] = {"a": a, "b": b}
    if png is not None:
        from forestboard.view.render import pair_png  # matplotlib, only when a picture is asked for

        fp = out["fork_point"]
        va, vb = load_view(a), load_view(b)
        mark = None if fp is None else next((t for e, t in va.epochs if e == fp["epoch"]), None)
        try:
            pair_png(va, vb, png, mark=mark, labels=(f"A ({out['methods']['a']})", f"B ({out['methods']['b']})"))
        except OSError as err:
            raise UserError(f"--png {png}: cannot write it ({err.strerror or err})") from None
        out["png"] = png
    return out
