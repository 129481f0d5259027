"""``python -m caveat.bench sim|expert|collect|train|inference|eval|deploy|startup [--json] [--repeat N]``:
hot-path benchmarks with in-run baselines."""

from __future__ import annotations

import argparse
import importlib
import inspect
import json
import sys

from caveat.errors import user_errors

BENCHES = {"sim": "caveat.bench.sim", "expert": "caveat.bench.expert", "collect": "caveat.bench.collect",
           "train": "caveat.bench.train", "eval": "caveat.bench.evaluation",
           "inference": "caveat.bench.inference", "deploy": "caveat.bench.deploy", "startup": "caveat.bench.startup"}


@user_errors
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m caveat.bench", description=__doc__)
    ap.add_argument("name", choices=sorted(BENCHES), help="which benchmark")
    ap.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    ap.add_argument("--repeat", type=int, default=30, help="timed repetitions per measurement")
    ap.add_argument("--seed", type=int, default=0, help="scene seed")
    ap.add_argument("--family", default=None, help="scene family, for the benches that take one (expert, "
                                                   "collect: e.g. building, the building-scale case)")
    args = ap.parse_args(argv)
    run = importlib.import_module(BENCHES[args.name]).run
    # a bench that times whole episodes takes no repeat count: it gets the arguments its run() names
    given = {"repeat": args.repeat, "seed": args.seed}
    if args.family is not None:
        if "family" not in inspect.signature(run).parameters:
            raise SystemExit(f"python -m caveat.bench {args.name} takes no --family")
        given["family"] = args.family
    result = run(**{k: v for k, v in given.items() if k in inspect.signature(run).parameters})
    if args.json:
        print(json.dumps(result))
    else:
        width = max(len(k) for k in result)
        for k, v in result.items():
            print(f"{k:<{width}}  {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
