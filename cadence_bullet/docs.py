"""The generated blocks of the README and docs/: tables written from committed files, never by hand.

A block sits between ``<!-- NAME:begin -->`` and ``<!-- NAME:end -->``; ``python -m cadence_bullet.docs``
rewrites every block of every page from the committed file it names, ``--check`` only says which
are stale (exit 1), and a test runs the check, so a number in a block always matches its file.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections.abc import Callable
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PAGES = ("README.md", "docs/results.md")
QUICK_MODEL = "models/quick-7/mde-slim-I"


def depth_network() -> str:
    """The committed quick depth network's test scores per width, from its metrics files."""
    from cadence_bullet.perception.train import model_spec

    folder = REPO / QUICK_MODEL
    own = json.loads((folder / "metrics.json").read_text())["test"]
    unseen = json.loads((folder / "metrics-quick-8.json").read_text())["test"]
    spec = model_spec(folder)
    lines = [f"From `{QUICK_MODEL}/metrics.json` (the 10,000 test images of quick-7) and `metrics-quick-8.json` "
             "(2,000 test images of a world never trained on); near: pixels nearer than 32 m; priced size: "
             "the size the energy profile charges.", "",
             "| rho (priced size) | AbsRel | delta < 1.25 | RMSE [m] | R2 without sky | near AbsRel | "
             "unseen world: AbsRel / delta < 1.25 |", "|---|---|---|---|---|---|---|"]
    for rho in spec.rhos:
        s, u = own[f"{rho:g}"], unseen[f"{rho:g}"]
        lines.append(f"| {rho:g} ({spec.priced_size(rho):.1f}) | {s['abs_rel']:.3f} | {s['delta1']:.3f} | "
                     f"{s['rmse']:.2f} | {s['r2_no_sky']:.3f} | {s['near_abs_rel']:.3f} | "
                     f"{u['abs_rel']:.3f} / {u['delta1']:.3f} |")
    return "\n".join(lines) + "\n"


def jetson_table() -> str:
    """The shipped Jetson Orin Nano profile (the paper's Table I)."""
    from cadence_bullet.energy.profile import load_profile

    return load_profile("jetson-orin-nano").table_md()


BLOCKS: dict[str, Callable[[], str]] = {"depth-network": depth_network, "jetson-table": jetson_table}


def _pattern(name: str) -> re.Pattern:
    return re.compile(rf"(<!-- {name}:begin -->\n)(.*?)(<!-- {name}:end -->)", re.S)


def refresh(text: str) -> tuple[str, list[str]]:
    """``text`` with every block rewritten, and the names of the blocks that changed."""
    stale = []
    for name, make in BLOCKS.items():
        pattern = _pattern(name)
        if not pattern.search(text):
            continue
        body = make()
        new = pattern.sub(lambda m, body=body: m.group(1) + body + m.group(3), text)
        if new != text:
            stale.append(name)
        text = new
    return text, stale


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m cadence_bullet.docs", description=__doc__.split("\n")[0])
    parser.add_argument("--check", action="store_true", help="only say which blocks are stale (exit 1 if any)")
    args = parser.parse_args(argv)
    from cadence_bullet.fsutil import atomic_write_bytes

    stale_pages = []
    for page in PAGES:
        path = REPO / page
        text, stale = refresh(path.read_text())
        if stale:
            stale_pages.append(f"{page}: {', '.join(stale)}")
            if not args.check:
                atomic_write_bytes(path, text.encode())
    for line in stale_pages:
        print(("stale " if args.check else "rewrote ") + line)
    return 1 if args.check and stale_pages else 0


if __name__ == "__main__":
    sys.exit(main())
