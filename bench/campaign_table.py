#!/usr/bin/env python3
"""One campaign table from a measurement campaign's folder and the earlier campaigns that
hold the other cases of the same seeded draws.

Usage: python bench/campaign_table.py OUT [SCENARIO=FOLDER ...]

OUT holds ``<sweep>_runs`` of the cases swept there (``bench/robust_campaign.py
--measurement --controllers ...``); each SCENARIO=FOLDER names the earlier campaign whose
``<sweep>_runs`` give that scenario's other cases (defaults: the open road's from
docs/campaign/robust, the paper's road's and the test track's from
docs/campaign/measurement1000). Only the draws OUT swept are kept. Prints the table of
``robust_campaign.measurement_table``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd
import robust_campaign as rc

BASES = {"open_road": "docs/campaign/robust", "paper": "docs/campaign/measurement1000",
         "test_track": "docs/campaign/measurement1000"}


def compose(out: Path, bases: dict[str, str]) -> dict[str, pd.DataFrame]:
    res = {}
    for scenario, folder in bases.items():
        for suffix in ("", "_comp"):
            name = scenario + suffix
            if not (out / f"{name}_runs").exists():
                continue
            new = rc.read_rows(out / f"{name}_runs")
            base = rc.read_rows(Path(folder) / f"{name}_runs")
            base = base[~base.controller.isin(set(new.controller))
                        & base["sample"].isin(set(new["sample"]))]
            res[name] = pd.concat([base, new], ignore_index=True)
    return res


def main(argv: list[str]) -> int:
    if not argv:
        print(__doc__)
        return 2
    bases = dict(BASES)
    bases.update(dict(a.split("=", 1) for a in argv[1:]))
    print("\n".join(rc.measurement_table(compose(Path(argv[0]), bases))))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
