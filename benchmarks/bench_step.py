"""Step-cost benchmark; see smc_pin/bench.py. Usage: python benchmarks/bench_step.py [--json]"""

import argparse

from smc_pin.bench import main

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    parser.add_argument("--steps", type=int, default=3000, help="timed steps per robot")
    args = parser.parse_args()
    main(as_json=args.json, steps=args.steps)
