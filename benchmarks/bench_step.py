"""Step-cost benchmark (see smc_pin/apps/bench.py).

Usage: python benchmarks/bench_step.py [--json]
"""

import argparse
import sys

from smc_pin.apps.bench import main, parse_chains, parse_list
from smc_pin.errors import SmcPinError

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    parser.add_argument("--steps", type=int, default=3000, help="timed steps per robot")
    parser.add_argument("--robots", default="two_link,ur5,panda", help="shipped configs to time")
    parser.add_argument("--chains", default="2,6,12,24,40", help="joint counts of generated chains")
    parser.add_argument("--cpu", type=int, help="pin the process to this CPU (Linux)")
    args = parser.parse_args()
    try:
        main(as_json=args.json, steps=args.steps, robots=parse_list(args.robots),
             chains=parse_chains(args.chains), cpu=args.cpu)  # fmt: skip
    except SmcPinError as exc:
        sys.exit(f"bench_step.py: error: {exc}")
