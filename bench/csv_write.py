#!/usr/bin/env python3
"""Writing a long run's record as CSV: ``lanekeep.system.csv_out.write_csv`` against the
pandas ``to_csv`` it replaced, on the record of a 65,000 s run (1,625,001 rows of the
default record's 26 columns), in the same process, interleaved rounds.

Usage: python bench/csv_write.py [--rows N] [--rounds K]
"""

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from lanekeep.system.csv_out import write_csv


def record(rows: int) -> pd.DataFrame:
    rng = np.random.default_rng(0)
    df = pd.DataFrame(rng.standard_normal((rows, 23)), columns=[f"r{i}" for i in range(23)])
    df.insert(0, "time", np.arange(rows) * 0.04)
    for c in ("barrier_active", "saturated", "status"):
        df[c] = rng.integers(0, 2, rows)
    return df


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rows", type=int, default=1_625_001)
    p.add_argument("--rounds", type=int, default=3)
    a = p.parse_args()
    df = record(a.rows)
    ratios = []
    with tempfile.TemporaryDirectory() as d:
        for k in range(a.rounds):
            t = time.perf_counter()
            df.to_csv(Path(d) / "pandas.csv", index=False)
            tp = time.perf_counter() - t
            t = time.perf_counter()
            write_csv(df, Path(d) / "lanekeep.csv")
            tl = time.perf_counter() - t
            ratios.append(tp / tl)
            print(f"round {k + 1}: pandas to_csv {tp:.2f} s, write_csv {tl:.2f} s, "
                  f"{tp / tl:.1f}x")
        back = pd.read_csv(Path(d) / "lanekeep.csv")
        assert back.equals(df), "write_csv did not round-trip the record"
    print(f"{a.rows} rows: write_csv is {statistics.median(ratios):.1f}x faster than "
          f"pandas to_csv (median of {a.rounds} rounds)")


if __name__ == "__main__":
    main()
