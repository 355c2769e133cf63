"""The one pricing rule every proposal source uses: B(C, v), the predicted interval and tick rounding."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from governor.derive.cost import (
    COST_DIGITS,
    Quote,
    Unpriceable,
    bid_price,
    bid_seconds,
    exec_energy,
    exec_ticks,
    quote,
    start_tick,
    to_ticks,
)
from governor.events import Params
from governor.model import Anchor
from governor.proposals import TravelClaim

_work = st.floats(min_value=0.0, max_value=1e5, allow_nan=False)
_power = st.floats(min_value=1e-3, max_value=1e3, allow_nan=False)
_seconds = st.floats(min_value=0.0, max_value=1e6, allow_nan=False)
_tick = st.sampled_from([0.05, 0.1, 0.2, 0.25, 0.5, 1.0])


def _claim(rid: str, energy: float, ticks: int) -> TravelClaim:
    return TravelClaim(robot=rid, path=(), energy=energy, ticks=ticks, exec_energy=0.0)


@given(_seconds, _tick)
def test_tick_rounding_is_the_ceiling_with_a_tolerance(seconds: float, tick_s: float) -> None:
    assert to_ticks(seconds, tick_s) == int(math.ceil(seconds / tick_s - 1e-9))


def test_a_duration_that_is_a_whole_number_of_ticks_up_to_rounding_is_not_rounded_up() -> None:
    assert to_ticks(0.3, 0.1) == 3 and to_ticks(0.0, 0.1) == 0 and to_ticks(0.30001, 0.1) == 4
    with pytest.raises(ValueError):
        to_ticks(math.inf, 0.1)


@given(_work, st.lists(_power, min_size=1, max_size=2), _tick, st.floats(min_value=0.0, max_value=10.0),
       st.lists(st.tuples(st.floats(min_value=0.0, max_value=1e4), st.integers(0, 500)), min_size=1, max_size=2),
       st.integers(0, 10**5), st.one_of(st.none(), st.integers(0, 10**5)))
def test_quote_is_the_sources_interval_and_price_rule(work: float, powers: list[float], tick_s: float, gamma: float,
                                                      travel: list[tuple[float, int]], now: int,
                                                      earliest: int | None) -> None:
    claims = [_claim(f"r{i}", e, t) for i, (e, t) in enumerate(travel)]
    anchor = None if earliest is None else Anchor(earliest=earliest)
    q = quote(now, anchor, work, powers, claims, Params(gamma=gamma, tick_s=tick_s))
    exec_s = work / sum(powers)
    start = max(now, earliest or 0)
    end = start + max(t for _, t in travel) + int(math.ceil(exec_s / tick_s - 1e-9)) + 1
    assert q == Quote(start=start, end=end, cost=round(sum(e for e, _ in travel) + gamma * exec_s, COST_DIGITS))
    assert q.end - q.start - max(t for _, t in travel) - 1 == exec_ticks(work, powers, tick_s)


@given(_work, _power, st.floats(min_value=0.0, max_value=10.0), st.floats(min_value=0.0, max_value=1e4))
def test_the_replanners_price_weights_work_before_dividing_by_power(work: float, power: float, gamma: float,
                                                                    energy: float) -> None:
    assert bid_price([energy], work, [power], gamma, weight_work_first=True) == energy + gamma * work / power
    assert bid_price([energy], work, [power], gamma) == energy + gamma * (work / power)


def test_a_coalition_without_power_is_unpriceable_unless_the_source_says_what_it_means() -> None:
    claims = [_claim("r1", 2.0, 3)]
    assert bid_seconds(5.0, [0.0]) == math.inf
    with pytest.raises(Unpriceable):
        quote(0, None, 5.0, [0.0], claims, Params())
    q = quote(4, Anchor(earliest=2), 5.0, [0.0], claims, Params(), unpowered_ticks=10**9)
    assert q.start == 4 and q.end == 4 + 3 + 10**9 + 1 and q.cost == math.inf


def test_work_starts_no_earlier_than_its_anchor_and_claims_at_least_the_declared_energy() -> None:
    assert start_tick(5, None) == 5 and start_tick(5, Anchor(earliest=9)) == 9 and start_tick(12, Anchor(earliest=9)) == 12
    assert exec_energy(1.5, 4.0) == 6.0 and exec_energy(0.5, 4.0) == 4.0
