"""Regenerate every committed file that is derived from the code (run after changing it).

``python -m lanekeep.study.regenerate [ROOT]`` rewrites, below the checkout ``ROOT``:

* the variable tables in ``fmu_src/LaneKeepingController/readme.md`` and
  ``plant_models/BicyclePlant/readme.md`` (from :mod:`lanekeep.fmi.variables`);
* the scenario tables in ``plant_models/BicyclePlant/scenarios/`` (from
  :mod:`lanekeep.study.scenarios`);
* the reference CSVs of both FMU folders (from :mod:`lanekeep.fmi.reference`);
* the ``ssp/`` folder (from :mod:`lanekeep.study.cases`).

The tests check that each committed file equals what this writes.
"""

from __future__ import annotations

import sys
from pathlib import Path


def regenerate(root: Path) -> list[Path]:
    """Rewrite the derived files below ``root``; returns the paths written."""
    from lanekeep.fmi.controller_slave import ControllerSlave
    from lanekeep.fmi.plant_slave import PlantSlave
    from lanekeep.fmi.reference import write_all
    from lanekeep.fmi.variables import readme_with_table
    from lanekeep.study.cases import write_ssp_dir
    from lanekeep.study.scenarios import write_tables

    root = Path(root)
    written = []
    for path, slave in ((root / "fmu_src/LaneKeepingController/readme.md", ControllerSlave),
                        (root / "plant_models/BicyclePlant/readme.md", PlantSlave)):
        path.write_text(readme_with_table(path.read_text(), slave.VARIABLES,
                                          slave.continuous_outputs()))
        written.append(path)
    written += write_tables(root / "plant_models/BicyclePlant/scenarios")
    written += write_all(root)
    written += write_ssp_dir(root / "ssp")
    return written


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    for path in regenerate(Path(argv[0] if argv else ".")):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
