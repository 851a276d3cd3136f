#!/usr/bin/env python
"""A screenshot of an HTML page (a study's report/index.html) in headless Chromium, to see what a
reader sees: the figures rendered, the flights playing (their first frame).

    make chromium        # Debian's chromium package, once (needs root)
    python scripts/screenshot_page.py --page runs/experiment-quick/report/index.html --out page.png

Chromium runs with a fresh profile and without its background networking (a closed network
refuses those connections); the page needs nothing outside itself.
"""

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--page", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True, help="a .png that does not exist yet")
    parser.add_argument("--width", type=int, default=1200, help="window width, pixels")
    parser.add_argument("--height", type=int, default=4000, help="window height, pixels (the part of the page shot)")
    args = parser.parse_args()
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        print("error: no chromium on PATH; install it with make chromium", file=sys.stderr)
        return 2
    if not args.page.is_file():
        print(f"error: {args.page}: no such page", file=sys.stderr)
        return 2
    if args.out.exists() or args.out.suffix != ".png":
        print(f"error: --out {args.out}: give a new .png file", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as profile:
        tmp = Path(profile) / "shot.png"
        done = subprocess.run([chromium, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                               "--no-first-run", "--disable-background-networking", "--disable-component-update",
                               "--disable-sync", "--hide-scrollbars", f"--user-data-dir={profile}",
                               f"--window-size={args.width},{args.height}", f"--screenshot={tmp}",
                               args.page.resolve().as_uri()], capture_output=True, text=True, timeout=120)
        if done.returncode != 0 or not tmp.is_file():
            print(f"error: chromium exited {done.returncode}: {done.stderr.strip().splitlines()[-1:]}", file=sys.stderr)
            return 2
        args.out.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(tmp, args.out)  # written whole in the temporary folder, then moved
    print(f"{args.out}: {args.page} at {args.width} x {args.height} px")
    return 0


if __name__ == "__main__":
    sys.exit(main())
