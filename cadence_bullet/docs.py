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
PAGES = ("README.md", "docs/results.md", "docs/configuration.md", "docs/benchmarks.md")
QUICK_MODEL = "models/quick-7/mde-slim-I"
NAVIGATOR = "results/quick-navigator"
"""The navigator with memory's committed results (docs/configs/map-route.yaml, 3 seeds)."""
STUDY = "results/quick"
"""The paper's study on the quick preset's defaults (``cadence experiment --preset quick --seeds 0,1,2``)."""
BENCH = "results/bench"
"""The committed benchmark records (``python -m cadence_bullet.bench NAME --record results/bench``)."""


def depth_network() -> str:
    """The committed quick depth network's test scores per width, from its metrics files."""
    from cadence_bullet.perception.model_folder import model_spec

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


def _field_docs(cls: type) -> dict[str, str]:
    """The docstring under each field of a config dataclass (the string that follows it in the source)."""
    import ast
    import inspect
    import textwrap

    body = ast.parse(textwrap.dedent(inspect.getsource(cls))).body[0].body
    docs = {}
    for field, after in zip(body, body[1:], strict=False):  # each statement and the next
        if (isinstance(field, ast.AnnAssign) and isinstance(field.target, ast.Name)
                and isinstance(after, ast.Expr) and isinstance(after.value, ast.Constant)
                and isinstance(after.value.value, str)):
            docs[field.target.id] = " ".join(after.value.value.split())
    return docs


def _type_name(hint) -> str:
    """A field's type as a reader wants it: a Literal's choices, ``tuple[float, ...]``, ``int``."""
    import typing

    origin = typing.get_origin(hint)
    if origin is typing.Literal:
        return " or ".join(f"`{json.dumps(c)}`" for c in typing.get_args(hint))
    if origin is not None:
        args = ", ".join("..." if a is Ellipsis else _type_name(a) for a in typing.get_args(hint))
        name = "optional" if origin is typing.Union else origin.__name__
        return f"{name}[{args}]"
    return "None" if hint is type(None) else hint.__name__


def _cell(value) -> str:
    text = json.dumps(value) if isinstance(value, (str, bool)) or value is None else repr(value)
    return "`" + text.replace("|", "\\|") + "`"


def configuration() -> str:
    """Every key of every config section: its type, its value on each named preset, its meaning,
    from the dataclasses and the docstrings under their fields (cadence_bullet/config.py)."""
    import dataclasses
    import typing

    from cadence_bullet.config import PRESETS, Preset

    names = list(PRESETS)
    lines = []
    for section in dataclasses.fields(Preset):
        cls = type(getattr(Preset(), section.name))
        if not dataclasses.is_dataclass(cls):
            continue
        docs, hints = _field_docs(cls), typing.get_type_hints(cls)
        lines += [f"### `{section.name}`", "", " ".join((cls.__doc__ or "").split()), "",
                  f"| key | type | {' | '.join(names)} | meaning |", "|---" * (len(names) + 3) + "|"]
        for f in dataclasses.fields(cls):
            values = [getattr(getattr(PRESETS[n], section.name), f.name) for n in names]
            cells = [_cell(v) for v in values]
            type_name = _type_name(hints[f.name])
            lines.append(f"| `{f.name}` | {type_name} | {' | '.join(cells)} | {docs.get(f.name, '')} |")
        lines.append("")
    return "\n".join(lines)


def _source(folder: str, study: dict) -> str:
    """Where a results block comes from: the folder, the commit and the command that wrote it."""
    commit = (study.get("commit") or "?")[:7] + (" with uncommitted changes" if study.get("dirty") else "")
    return (f"From `{folder}/` (written at commit {commit} by `{' '.join(study['command'])}`; `cadence report "
            f"--results {folder} --out DIR` rebuilds it and its figures):")


def navigator() -> str:
    """The navigator with memory on rendered depth, seed by seed, from its committed results folder."""
    from cadence_bullet.analysis.results import results_tables

    tables = results_tables(REPO / NAVIGATOR)
    return _source(NAVIGATOR, tables["study"]) + "\n\n" + tables["md"]


def _baseline_order(name: str) -> tuple:
    """The planners from the oracle down (each on true occupancy, then on the estimate from the
    widest width down), then greedy and random."""
    planner, _, rho = name.partition(" at rho ")
    ranks = ("astar", "seen_map", "map_plan", "map_route", "greedy", "random")
    return (ranks.index(planner) if planner in ranks else len(ranks), planner, -float(rho) if rho else -2.0)


def study(folder: str = STUDY) -> str:
    """The paper's study, seed by seed, with its headline table and the claims, from its results folder."""
    from cadence_bullet.analysis.results import results_tables

    tables = results_tables(REPO / folder)
    return _source(folder, tables["study"]) + "\n\n" + tables["md"]


def study_headline(folder: str = STUDY) -> str:
    """The README's lines of the study: per policy the test success and the depth energy per path,
    mean +- sd over the seeds; each adaptive policy against the largest static pipeline, with the
    95 % interval of each difference over the seeds; the baselines on the same test paths."""
    from cadence_bullet.analysis.results import load_results, results_tables

    tables = results_tables(REPO / folder)
    table, n_paths = tables["headline"], load_results(REPO / folder)[1][0]["summary"]["paths"]

    def interval(c: dict, key: str) -> str:
        lo_hi = c["interval"][key]
        return "" if lo_hi is None else f" [{lo_hi[0]:+.1f}, {lo_hi[1]:+.1f}]"

    lines = ["| policy | seeds | test success | depth energy per path | against the largest static pipeline |",
             "|---|---|---|---|---|"]
    for name, v in table.items():
        c = v.get("vs_largest_static")
        against = "" if c is None else (
            f"success {c['success_points']:+.1f} points{interval(c, 'success_points')}, energy "
            + ("n/a" if c["energy"] is None else f"{c['energy']:+.1f} %{interval(c, 'energy')}"))
        lines.append(f"| {name} | {v['success']['seeds']} | {100 * v['success']['mean']:.1f} +- "
                     f"{100 * v['success']['sd']:.1f} % | {v['energy']['mean']:,.0f} mJ | {against} |")
    for name, b in sorted(tables["baselines"].items(), key=lambda kv: _baseline_order(kv[0])):
        lines.append(f"| {name} (baseline, {b['paths']:,} paths) | | {100 * b['success_rate']:.1f} % | "
                     f"{b['mean_energy_mJ']:,.0f} mJ | |")
    against = next((v["vs_largest_static"]["against"] for v in table.values() if "vs_largest_static" in v), None)
    note = f"; the largest static pipeline: {against}" if against else ""
    return (f"From `{folder}/` (every world's {n_paths:,} hold-out test paths; static rho R: the slimmable network "
            f"held at width R; adaptive: the widths it chooses from; intervals: 95 % Welch t over the "
            f"seeds{note}):\n\n" + "\n".join(lines) + "\n")


def _number(v) -> str:
    if isinstance(v, bool) or v is None:
        return str(v).lower()
    if isinstance(v, int):
        return f"{v:,}"
    if isinstance(v, float):
        return f"{v:,.1f}" if abs(v) >= 100 else f"{v:.3g}"
    return f"`{v}`"


def _flat(result: dict, prefix: str = "") -> list[tuple[str, object]]:
    """(key, scalar) pairs of a benchmark result, nested objects as ``key[inner]``."""
    pairs = []
    for k in sorted(result):
        v, name = result[k], f"{prefix}[{k}]" if prefix else k
        pairs += _flat(v, name) if isinstance(v, dict) else [(name, v)]
    return pairs


def benchmarks() -> str:
    """Every benchmark target against its committed record, then every number of every record."""
    from cadence_bullet.bench.records import TARGETS, read_records

    records = read_records(REPO / BENCH)
    lines = [f"From `{BENCH}/` (`python -m cadence_bullet.bench NAME --record {BENCH}` rewrites one):", "",
             "| benchmark | target | bound | measured | ratio | met |", "|---|---|---|---|---|---|"]
    for t in TARGETS:
        if t.bench not in records:
            lines.append(f"| {t.bench} | {t.what} | {'>=' if t.at_least else '<='} {_number(t.bound)} {t.unit} | "
                         "not recorded | | |")
            continue
        r = records[t.bench]["result"]
        lines.append(f"| {t.bench} | {t.what} | {'>=' if t.at_least else '<='} {_number(t.bound)} {t.unit} | "
                     f"{_number(t.value(r))} | {t.ratio(r):.2f}x | {'yes' if t.met(r) else '**no**'} |")
    for name, rec in records.items():
        commit = (rec.get("commit") or "?")[:7] + (" with uncommitted changes" if rec.get("dirty") else "")
        lines += ["", f"#### {name}", "",
                  f"`{' '.join(rec['command'])}`, commit {commit}, {rec['cpu']} ({rec['cores']} cores, torch "
                  f"{rec['torch_cpu_capability']}), {rec['seconds']:,.0f} s:", "", "| key | value |", "|---|---|"]
        lines += [f"| `{k}` | {_number(v)} |" for k, v in _flat(rec["result"])]
    return "\n".join(lines) + "\n"


BLOCKS: dict[str, Callable[[], str]] = {"depth-network": depth_network, "jetson-table": jetson_table,
                                        "configuration": configuration, "navigator": navigator,
                                        "study": study, "study-headline": study_headline, "benchmarks": benchmarks}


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
