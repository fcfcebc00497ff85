"""One table of latencies against a baseline measured in the same run, as the benchmarks print them."""

from __future__ import annotations

import numpy as np


def print_against(what: str, rows: list[tuple[str, list[float]]]) -> None:
    """``rows``: (name, latencies in ms); the last row is the baseline of the ratio column."""
    print(f"{what} | count | median ms | p95 ms | median / the last row's")
    base = np.median(rows[-1][1])
    for name, values in rows:
        v = np.asarray(values)
        print(f"{name} | {len(v)} | {np.median(v):.2f} | {np.percentile(v, 95):.2f} | {np.median(v) / base:.2f}")
