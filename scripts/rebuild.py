"""Rebuild a registered result and check it against its records (`vla.provenance`):

    python scripts/rebuild.py docs/libero                 # print the commands, compare what is there
    python scripts/rebuild.py docs/libero --run           # run them into outputs/rebuild/libero, compare
    python scripts/rebuild.py docs --root /scratch/lift   # another rebuild root

The commands collect the data and train the policies the report's evaluations read, under the rebuild
root (never over data/ or the original outputs). Then every recorded fingerprint (datasets, checkpoints)
is compared with the rebuilt one: match, differs, missing, or "no fingerprint recorded: cannot be checked".
Exit status 1 when something differs.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vla.provenance import compare, expected, rebuild_plan, records_dir, run_steps
from vla.utils.fingerprint import REPO


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("report", help="a registered report folder (e.g. docs/libero) or its records/")
    parser.add_argument("--root", help="where the rebuild writes (default: outputs/rebuild/<report name>)")
    parser.add_argument("--run", action="store_true", help="run the commands before comparing")
    args = parser.parse_args(argv)
    try:
        records = records_dir(args.report)
    except FileNotFoundError as err:
        sys.exit(f"rebuild: {err}")
    root = Path(args.root) if args.root else REPO / "outputs" / "rebuild" / Path(args.report).resolve().name
    steps = rebuild_plan(records, root.resolve())
    for kind, title in (("data", "data"), ("train", "policies")):
        chosen = [s for s in steps if s.kind == kind]
        print(f"## {title} ({len(chosen)} command(s))")
        for step in chosen:
            print(step.command() + (f"   # {step.note}" if step.note else ""))
    if args.run:
        run_steps(steps)
    verdicts = compare(expected(records, root.resolve(), steps))
    print(f"## fingerprints ({records} against {root})")
    for verdict in verdicts:
        print(verdict.line())
    return 1 if any(v.status == "differs" for v in verdicts) else 0


if __name__ == "__main__":
    sys.exit(main())
