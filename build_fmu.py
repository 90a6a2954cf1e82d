#!/usr/bin/env python3
"""Build dist/LaneKeepingController.fmu, dist/BicyclePlant.fmu and dist/LaneKeeping.ssp.

Thin: calls lanekeep.fmi.build and lanekeep.system.ssp. Usage: python build_fmu.py [--out DIR]
"""

import argparse
import sys
from pathlib import Path

from lanekeep.fmi.build import BuildError, build_all
from lanekeep.study.cases import pack_ssp
from lanekeep.system.archive import ArchiveError
from lanekeep.system.ssp import SSPError


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="dist", help="output folder (default dist)")
    args = p.parse_args(argv)
    root = Path(__file__).resolve().parent
    try:
        built = build_all(Path(args.out), root)
        built["ssp"] = pack_ssp(root / "ssp", built, Path(args.out) / "LaneKeeping.ssp")
    except (BuildError, SSPError, ArchiveError) as exc:
        print(f"build_fmu: {exc}", file=sys.stderr)
        return 1
    for path in built.values():
        print(f"built {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
