"""Results anyone can check: a study's summaries as small JSON, and its tables drawn from them alone.

``cadence report`` writes, beside its figures, a ``results/`` folder; ``cadence experiment`` adds
the depth networks' scores to its report's. Copied to ``results/NAME/`` and committed, it is what
the README's and the docs' generated result blocks are written from (``python -m
cadence_bullet.docs``), and ``cadence report --results results/NAME`` rebuilds the headline table,
the paper's claims and the success-energy figure from it, without a run folder::

    study.json                    what ran: the commit, the command, the preset, the energy profile,
                                  the random and greedy baselines on the same test paths
    depth.json                    (a study's) per depth network: alpha, widths, priced size and test
                                  metrics per width
    policies/RUN.json             per trained policy and seed: mode and widths, the network it saw,
                                  the test summary (success overall, per level and per world, energy,
                                  acquisitions, latency, steps), the test paths it solved (a bitmap
                                  per world), the best validation success, the minutes it took, the
                                  commit of the code that trained it (null for runs that predate it)

Every file is a few kB: a policy's 1,000 test paths are 250 hex digits a world.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from cadence_bullet.errors import DatasetError
from cadence_bullet.fsutil import atomic_write_json
from cadence_bullet.provenance import git_commit

SCHEMA = 1
"""The layout version of every results file (``schema``)."""


def world_order(name: str) -> tuple:
    """Sort key of a world name: PRESET-SEED by preset, then by seed as a number (quick-7 before quick-10)."""
    preset, _, seed = name.rpartition("-")
    return (preset, int(seed)) if seed.isdigit() else (name, -1)


def _bits(solved: list[bool]) -> str:
    """[bool] -> hex digits, path 0 the first digit's highest bit."""
    padded = list(solved) + [False] * (-len(solved) % 4)
    return "".join(f"{int(''.join('1' if b else '0' for b in padded[i:i + 4]), 2):x}" for i in range(0, len(padded), 4))


def _unbits(hexdigits: str, n: int) -> list[bool]:
    return [c == "1" for c in "".join(f"{int(d, 16):04b}" for d in hexdigits)][:n]


def policy_record(run: dict) -> dict:
    """The results file of one loaded run folder (``analysis.report``'s run dicts: ``config``,
    ``summary``, ``paths``, ``network``, ``validation``, ``timing``)."""
    c = run["config"]
    by_world: dict[str, dict[int, bool]] = {}
    for p in run["paths"]:
        by_world.setdefault(str(p.get("world")), {})[int(p["path"])] = bool(p["success"])
    solved = {}
    for world, paths in by_world.items():
        if sorted(paths) != list(range(len(paths))):
            raise DatasetError(f"{run['name']}: its test.json scored a subset of the test paths of {world}; "
                               "results hold whole test splits")
        solved[world] = {"paths": len(paths), "solved_hex": _bits([paths[i] for i in range(len(paths))])}
    net = run.get("network")
    timing = run.get("timing") or {}
    minutes = {k[:-2]: round(timing[k] / 60.0, 1) for k in ("pretrain_s", "rl_s", "test_s") if k in timing}
    if minutes:
        minutes["total"] = round(sum(timing[k] for k in ("pretrain_s", "rl_s", "test_s") if k in timing) / 60.0, 1)
    return {"schema": SCHEMA, "name": run["name"], "policy": run["label"], "mode": run["mode"],
            "seed": int(c.get("seed", 0)), "static_rho": run["static_rho"],
            "rhos": list(c.get("preset", {}).get("nav", {}).get("rhos", ())) if run["mode"] == "adaptive" else [],
            "network": None if net is None else {"alpha": net.get("alpha"), "rhos": net.get("rhos")},
            "summary": run["summary"], "test_paths": solved,
            "best_val_success": max((v["success_rate"] for v in run["validation"]), default=None),
            "minutes": minutes, "code": c.get("code")}


def write_results(out: str | Path, runs: list[dict], baselines: dict, command: list[str] | None = None,
                  profile: str | None = None) -> Path:
    """``out``/study.json and ``out``/policies/RUN.json for the loaded ``runs``; returns ``out``."""
    out = Path(out)
    for run in runs:
        atomic_write_json(out / "policies" / f"{run['name']}.json", policy_record(run))
    preset = runs[0]["config"].get("preset", {})
    atomic_write_json(out / "study.json", {
        "schema": SCHEMA, **git_commit(), "command": list(sys.argv if command is None else command),
        "preset": preset.get("name"), "energy_profile": profile or preset.get("energy", {}).get("profile"),
        "runs": [r["name"] for r in runs], "baselines": baselines})
    return out


def write_depth(out: str | Path, depth: dict[str, dict]) -> None:
    """``out``/depth.json: per depth network its alpha, priced size per width and test metrics per
    width (a study's ``metrics.json`` files, the hold-out part left out)."""
    atomic_write_json(Path(out) / "depth.json", {"schema": SCHEMA, "networks": {
        name: {"alpha": d.get("alpha"), "priced_size": d.get("priced_size"), "test": d["test"]}
        for name, d in depth.items()}})


def _read(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise DatasetError(f"{path}: missing (a results folder holds study.json and policies/; cadence report "
                           "writes one)") from None
    except ValueError as e:
        raise DatasetError(f"{path}: not valid JSON ({e})") from None
    if not isinstance(data, dict) or data.get("schema") != SCHEMA:
        raise DatasetError(f"{path}: not a results file of schema {SCHEMA}")
    return data


def load_results(folder: str | Path) -> tuple[dict, list[dict], dict[str, dict]]:
    """(study, runs, depth networks) of a results folder; the runs are the dicts that
    ``analysis.report.headline`` and ``path_union_saturation`` take (``paths`` rebuilt from the
    bitmaps), in study.json's order."""
    folder = Path(folder)
    study = _read(folder / "study.json")
    runs = []
    for name in study["runs"]:
        r = _read(folder / "policies" / f"{name}.json")
        paths = [{"world": world, "path": i, "success": ok} for world, t in r["test_paths"].items()
                 for i, ok in enumerate(_unbits(t["solved_hex"], t["paths"]))]
        config = {"seed": r["seed"], "static_rho": r["static_rho"], "preset": {"nav": {"rhos": r["rhos"]}}}
        runs.append({**r, "label": r["policy"], "config": config, "paths": paths})
    depth = _read(folder / "depth.json")["networks"] if (folder / "depth.json").is_file() else {}
    return study, runs, depth


def results_tables(folder: str | Path) -> dict:
    """What a results folder gives: ``headline`` (``analysis.report.headline``), ``path_union``,
    ``claims`` (``analysis.claims.paper_claims``), ``baselines``, and ``md``: the policies by seed,
    the headline table and, where there are adaptive and static policies, the claims, as markdown."""
    from cadence_bullet.analysis.claims import claims_md, paper_claims
    from cadence_bullet.analysis.report import headline, headline_md, path_union_saturation

    study, runs, depth = load_results(folder)
    table, union = headline(runs), path_union_saturation(runs)
    claims = paper_claims(table, union, depth, study.get("energy_profile") or "")
    lines = ["| run | policy | seed | test success | per world | per level | depth energy per path (mJ) | minutes |",
             "|---|---|---|---|---|---|---|---|"]
    for r in runs + [{"name": "", "policy": name, "seed": "", "summary": s, "minutes": {}}
                     for name, s in study["baselines"].items()]:
        s = r["summary"]
        worlds = ", ".join(f"{w} {100 * v:.1f}" for w, v in sorted(s.get("success_per_world", {}).items(),
                                                                          key=lambda kv: world_order(kv[0])))
        by_level = sorted(s["success_per_level"].items(), key=lambda kv: int(kv[0]))
        levels = " / ".join(f"{100 * v:.0f}" for _, v in by_level)
        lines.append(f"| {r['name']} | {r['policy']} | {r['seed']} | {100 * s['success_rate']:.1f} % | {worlds} | "
                     f"{levels} | {s['mean_energy_mJ']:.0f} | {r['minutes'].get('total', '')} |")
    md = "\n".join(lines) + "\n\n" + headline_md(table)
    if any("vs_largest_static" in v for v in table.values()):
        md += "\n" + claims_md(claims)
    return {"study": study, "headline": table, "path_union": union, "claims": claims,
            "baselines": study["baselines"], "md": md}


def results_report(folder: str | Path, out: str | Path) -> dict:
    """``out``/report.md (:func:`results_tables`' markdown), report.json (the headline, the path
    union, the claims, the baselines) and the summary figures (``analysis.report.summary_figures``),
    from the results folder alone."""
    from cadence_bullet.analysis.report import summary_figures
    from cadence_bullet.fsutil import atomic_write_bytes
    from cadence_bullet.outputs import owned_output

    tables = results_tables(folder)
    _, runs, _ = load_results(folder)
    out = Path(out)
    with owned_output(out, "report"):
        out.mkdir(parents=True, exist_ok=True)
        for name, data in summary_figures(runs, tables["baselines"]).items():
            atomic_write_bytes(out / name, data)
        keep = ("headline", "path_union", "claims", "baselines")
        atomic_write_json(out / "report.json", {k: tables[k] for k in keep})
        atomic_write_bytes(out / "report.md", tables["md"].encode())
    return tables
