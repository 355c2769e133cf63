"""Connect time of a client session to a listening router, with mutual TLS (keys made by `forestboard keys`) and
with plain TCP, median of N openings each. Prints numbers; it is not a timed test.

    .venv/bin/python bench/bench_connect.py [--runs 5]"""

from __future__ import annotations

import argparse
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from peers.bus.zenoh import ZenohBus, keyed_bus, zenoh_config


def _free_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def _median_open(make: Callable[[], ZenohBus], runs: int) -> float:
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        bus = make()
        times.append(time.perf_counter() - t0)
        bus.close()
    return statistics.median(times)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5, help="openings per transport (default 5)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-connect-") as tmp:
        kdir = Path(tmp) / "keys"
        made = subprocess.run([sys.executable, "-m", "forestboard", "keys", str(kdir), "factory"],
                              capture_output=True, text=True, timeout=120)
        if made.returncode != 0:
            print(made.stderr.strip(), file=sys.stderr)
            return 1
        tls_ep, tcp_ep = _free_endpoint().replace("tcp/", "tls/"), _free_endpoint()
        rt_tls = keyed_bus(kdir / "router", "router", listen=[tls_ep])
        rt_tcp = ZenohBus(zenoh_config(mode="router", listen=[tcp_ep]))
        try:
            t_tls = _median_open(lambda: keyed_bus(kdir / "r01", "r01", connect=[tls_ep]), args.runs)
            t_tcp = _median_open(lambda: ZenohBus(zenoh_config(mode="client", connect=[tcp_ep])), args.runs)
        finally:
            rt_tls.close()
            rt_tcp.close()
    print(f"connect time, client to router, median of {args.runs}: mutual TLS {t_tls * 1000:.1f} ms, "
          f"plain TCP {t_tcp * 1000:.1f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
