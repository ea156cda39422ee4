"""Calibration sensitivity of Paper B's findings: regenerate the table and figure of
docs/paper_b.md ("Calibration sensitivity").

    python examples/paper_b_sensitivity.py --write-docs   # the full grid (20-40 min)
    python examples/paper_b_sensitivity.py --tiny         # a 2-second smoke run

See cooplift_studies.paper_b_sensitivity for the grid and what each axis means.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from cooplift_studies import paper_b_sensitivity as sens

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tiny", action="store_true", help="the tiny test grid (0.02 s runs)")
    ap.add_argument("--write-docs", action="store_true", help="update docs/paper_b.md")
    ap.add_argument("--json", type=Path, help="also write the results here")
    args = ap.parse_args(argv)
    if args.tiny and args.write_docs:
        print("--tiny results do not go into the docs", file=sys.stderr)
        return 2
    data = sens.run_grid(sens.TINY if args.tiny else sens.GRID, log=print)
    if args.json:
        args.json.write_text(json.dumps(data, indent=1) + "\n")
    if args.write_docs:
        sens.write_docs(
            data,
            ROOT / "docs" / "paper_b.md",
            ROOT / "docs" / "data" / "paper_b_sensitivity.json",
            ROOT / "docs" / "img" / "paper_b_sensitivity.png",
        )
    print(sens.render_tables(data))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
