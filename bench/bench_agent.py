"""Agent benchmark: the scripted agent as a declared proposal source of the full method, in-process (memory bus,
robot peers and the agent in threads, lockstep).

Prints, per seed and as medians: the governor's decision time per epoch (the decision cycle's own CPU time,
`time.thread_time` of the governor thread; physics, peers and the agent's thinking are outside it) without and
with the agent, side by side; then, for the runs with the agent, the agent's proposals per kind, committed, and
rejected per predicate, read from the ledger (replay/sources.py's accounting). Prints numbers; not a timed test.

    .venv/bin/python bench/bench_agent.py                        # medium, seeds 42-46
    .venv/bin/python bench/bench_agent.py --scenario small --seeds 42,43"""

from __future__ import annotations

import argparse
import statistics
import threading
import time
from collections import Counter
from typing import Any


from forestboard.app.methods import method
from forestboard.runtime import tune_gc
from governor.events import AgentAnswered, Committed, EpochEnded, decode_event
from governor.service.journal import Journal
from governor.service.service import GovernorService
from ledger import MemoryStore
from peers.sources.agent import AgentClient
from peers.sources.agent_backends import ScriptedBackend
from peers.bus.memory import MemoryNetwork
from peers.convert import declare
from peers.robot.runner import PeerRunner
from replay.sources import accounts
from sim2d import generate


def run(scenario: str, seed: int, with_agent: bool) -> tuple[list[Any], float, int, float]:
    """(events, decision CPU seconds, epochs, wall seconds) of one lockstep mission."""
    scn = generate(scenario, seed)
    meth = method("ours")
    decl = declare(scn, "ours", beta=meth.beta, sources=("agent",) if with_agent else ())
    store = MemoryStore()
    journal = Journal(store, snapshot_every=1000)
    journal.append([decl], 0)
    net = MemoryNetwork()
    cycle = meth.cycle(seed, clock=time.thread_time)
    service = GovernorService(net.bus(), journal, cycle, answer_timeout=120.0, join_timeout=60.0)
    service.start()
    runners: list[Any] = [PeerRunner(net.bus(), decl.mission, r.id) for r in decl.robots]
    if with_agent:
        runners.append(AgentClient(net.bus(), decl.mission, "agent", ScriptedBackend()))
    threads = [threading.Thread(target=r.run, kwargs={"timeout": 1800}, daemon=True) for r in runners]
    t0 = time.perf_counter()
    for t in threads:
        t.start()
    service.run()
    wall = time.perf_counter() - t0
    for t in threads:
        t.join(timeout=30)
    service.close()
    evs = [decode_event(e.payload) for e in store.read(0, store.head().count)]
    return evs, cycle.stats.t_decide, sum(isinstance(e, EpochEnded) for e in evs), wall


def kind_of(pid: str) -> str:
    """The scripted agent's kind from a proposal id (`agent-e<epoch>-<k>-<kind>-...`; wrong ones `wrong-<kind>`)."""
    parts = pid.split("-")
    return f"wrong-{parts[4]}" if parts[3] == "wrong" else parts[3]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="medium")
    ap.add_argument("--seeds", default="42,43,44,45,46")
    args = ap.parse_args()
    tune_gc()
    seeds = [int(s) for s in args.seeds.split(",")]
    per: dict[bool, list[float]] = {False: [], True: []}
    kinds: Counter[str] = Counter()
    done: Counter[str] = Counter()
    rejected: Counter[str] = Counter()
    print(f"{'seed':>4} {'epochs':>6} {'ms/epoch':>9} {'epochs+A':>8} {'ms/epoch+A':>10} {'wall s':>7} {'wall+A s':>8}")
    for seed in seeds:
        _, t0, e0, w0 = run(args.scenario, seed, False)
        evs, t1, e1, w1 = run(args.scenario, seed, True)
        per[False].append(1e3 * t0 / e0)
        per[True].append(1e3 * t1 / e1)
        print(f"{seed:>4} {e0:>6} {per[False][-1]:>9.2f} {e1:>8} {per[True][-1]:>10.2f} {w0:>7.1f} {w1:>8.1f}")
        ids = [p for e in evs if isinstance(e, AgentAnswered) for p in e.proposals]
        kinds.update(kind_of(p) for p in ids)
        done.update(kind_of(e.proposal) for e in evs if isinstance(e, Committed) and e.source == "agent")
        rejected.update(accounts(evs)["agent"]["rejected"])
    med = {k: statistics.median(v) for k, v in per.items()}
    print(f"median decision ms/epoch: without {med[False]:.2f}, with the scripted agent {med[True]:.2f} "
          f"({med[True] - med[False]:+.2f} ms, {100 * (med[True] / med[False] - 1):+.1f} %)")
    print(f"agent proposals over {len(seeds)} seeds, per kind (proposed / committed):")
    for k in sorted(kinds):
        print(f"  {k:<14} {kinds[k]:>5} / {done[k]:>4}")
    print(f"  total          {sum(kinds.values()):>5} / {sum(done.values()):>4}")
    print("(a wrong-* proposal is wrong against the view it was made from; one the verifier passed had become "
          "valid by the time it was judged, e.g. the lock it ignored was released earlier in that epoch)")
    print("rejected per predicate (a proposal failing several counts under each): "
          + ", ".join(f"{p} {n}" for p, n in sorted(rejected.items())))


if __name__ == "__main__":
    main()
