#!/usr/bin/env python3
"""Build the native dist/LaneKeepingController.fmu, dist/BicyclePlant.fmu and
dist/LaneKeeping.ssp, their pythonfmu flavor with its own SSP in dist/python/, and the
native pair as FMI 3.0 in dist/fmi3/.

Thin: calls lanekeep.fmi.flavors. Usage: python build_fmu.py [--out DIR] [--no-cross]
(every platform via the ziglang package when it is installed; --no-cross: linux64 with cc).
"""

import argparse
import sys
from pathlib import Path

from lanekeep.fmi.build import BuildError
from lanekeep.fmi.flavors import build_flavors, cross_available
from lanekeep.fmi.native_build3 import build_fmi3_pair
from lanekeep.study.cases import pack_flavors
from lanekeep.system.archive import ArchiveError
from lanekeep.system.ssp import SSPError


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="dist", help="output folder (default dist)")
    p.add_argument("--no-cross", action="store_true",
                   help="native FMUs for linux64 only, with the system cc (no zig)")
    args = p.parse_args(argv)
    root = Path(__file__).resolve().parent
    try:
        built = build_flavors(Path(args.out), root, cross=False if args.no_cross else None)
        ssps = pack_flavors(root / "ssp", built, Path(args.out) / "LaneKeeping.ssp")
        fmi3 = build_fmi3_pair(Path(args.out) / "fmi3",
                               cross=False if args.no_cross else cross_available())
    except (BuildError, SSPError, ArchiveError) as exc:
        print(f"build_fmu: {exc}", file=sys.stderr)
        return 1
    for flavor, pair in built.items():
        for path in pair.values():
            print(f"built {path} ({flavor})")
    for path in fmi3.values():
        print(f"built {path} (native, FMI 3.0)")
    for flavor, ssp in ssps.items():
        print(f"built {ssp} (the {flavor} pair)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
