"""Command line: ``lanekeep paper``, and the commands the later modules add."""

from __future__ import annotations

import argparse
import logging
import sys


def _cmd_paper(args) -> int:
    from .paper import reproduce

    res = reproduce(args.out)
    print(f"wrote {args.out}/fig3.png, fig4.png, fig6.png, fig6.csv, summary.md")
    m = res["metrics"]
    print(f"preview peak e_y {m['preview.peak_e_y']:.3f} m, PD {m['pd.peak_e_y']:.3f} m, "
          f"PD + barrier {m['pd_barrier.peak_e_y']:.3f} m")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="lanekeep", description="Safeguard-protected preview "
                                "lane keeping: reproduction, FMUs, co-simulation.")
    p.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    sub = p.add_subparsers(dest="command", required=True)
    sp = sub.add_parser("paper", help="reproduce the paper's Figs. 3, 4 and 6 in-process")
    sp.add_argument("--out", default="out/paper", help="output folder (default out/paper)")
    sp.set_defaults(func=_cmd_paper)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        return args.func(args)
    except (ValueError, OSError) as exc:
        print(f"lanekeep: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
