"""python -m cadence_bullet.bench {world,render,cache,moves,network,env,smoke,cluster} [--json] [--record DIR]
(env: [--no-policy])"""

from __future__ import annotations

import argparse
import json
import sys
import time


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m cadence_bullet.bench")
    sub = parser.add_subparsers(dest="what", required=True)
    for name, help_ in (("world", "generate and load the quick and paper worlds"),
                        ("render", "RGB+depth views per second vs a naive one-body-per-object scene"),
                        ("cache", "observation cache build, lookups, A* paths, sizes"),
                        ("moves", "live/cache move agreement on quick worlds of three seeds"),
                        ("network", "depth-network latency per width, slimming overhead, training rate"),
                        ("env", "cached navigation env steps/s and double-DQN training steps/s"),
                        ("smoke", "the paper preset's smoke study from nothing against its 10 minutes, and the "
                                  "whole study's extrapolated cost"),
                        ("cluster", "the tiny study on a `ray start --head` cluster against the local Ray run: "
                                    "the same result bytes")):
        s = sub.add_parser(name, help=help_)
        s.add_argument("--json", action="store_true", help="print one JSON object")
        s.add_argument("--seed", type=int, default=7)
        s.add_argument("--record", metavar="DIR",
                       help="also write DIR/NAME.json: the result, the commit, the CPU (results/bench holds the "
                            "committed ones docs/benchmarks.md is written from)")
        if name == "env":
            s.add_argument("--no-policy", action="store_true",
                           help="skip training one quick policy with the defaults (about 5 minutes)")
    args = parser.parse_args(argv)
    if args.what == "world":
        from cadence_bullet.bench.world import run
    elif args.what == "render":
        from cadence_bullet.bench.render import run
    elif args.what == "cache":
        from cadence_bullet.bench.cache import run
    elif args.what == "moves":
        from cadence_bullet.bench.moves import run
    elif args.what == "network":
        from cadence_bullet.bench.network import run
    elif args.what == "smoke":
        from cadence_bullet.bench.smoke import run
    elif args.what == "cluster":
        from cadence_bullet.bench.cluster import run
    else:
        from cadence_bullet.bench.env import run
    from cadence_bullet.errors import CadenceError

    try:
        extra = {"policy": not args.no_policy} if args.what == "env" else {}
        if args.record:
            from cadence_bullet.bench.records import record_path

            record_path(args.record, args.what)  # a foreign file there: refused before the benchmark runs
        started = time.perf_counter()
        result = run(seed=args.seed, log=(lambda *a: None) if args.json else print, **extra)
        if args.record:
            from cadence_bullet.bench.records import write_record

            command = ["python", "-m", "cadence_bullet.bench", *(sys.argv[1:] if argv is None else argv)]
            write_record(args.record, args.what, result, time.perf_counter() - started, command)
    except (CadenceError, OSError) as e:  # OSError: the record's folder or file cannot be written
        print(f"error: {e}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(result, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
