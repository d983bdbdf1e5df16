"""Print the tabular learners' benchmark (robotd.bench.learning): bench/tabular.py [--quick]."""

from __future__ import annotations

import argparse
import json

from robotd.bench import learning


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="5 seeds, 100 episodes (smoke run)")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = parser.parse_args()
    result = learning.run(quick=args.quick)
    print(json.dumps(result, default=str) if args.json else learning.format_table(result))


if __name__ == "__main__":
    main()
