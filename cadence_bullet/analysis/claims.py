"""Whether the paper's claims held here, and the study's page.

:func:`paper_claims` turns the headline table (:func:`cadence_bullet.analysis.report.headline`),
the path-union analysis and the depth networks' test metrics into one verdict per claim: the
paper's number, ours with its 95 % interval over seeds, and held, contradicted or
inconclusive. :func:`study_page` writes them with the report's tables and figures as
``claims.md`` and a self-contained ``index.html``.
"""

from __future__ import annotations

import base64
import html
from pathlib import Path

from cadence_bullet.analysis.report import PAPER_HEADLINE
from cadence_bullet.analysis.stats import verdict
from cadence_bullet.fsutil import atomic_write_bytes

_NAV_CLAIMS = (  # (measure, the claim, the sign that holds it)
    ("energy", "CADENCE spends less depth-network energy per path than the largest static pipeline", -1),
    ("success", "CADENCE navigates more accurately (test success) than the largest static pipeline", +1),
    ("latency", "CADENCE's mean inference latency is lower", -1),
    ("acquisitions", "CADENCE acquires fewer camera images per path", -1),
    ("power", "CADENCE's mean power while inferring is lower", -1),
)
_PRICED = ("energy", "latency", "power")
"""Measures that are the energy profile's table times the widths a policy chose, not measurements."""


def _verdict(ok: bool | None) -> str:
    return "n/a" if ok is None else ("held" if ok else "contradicted")


def _interval(iv: list[float] | None, unit: str) -> str:
    return "one seed: no interval" if iv is None else f"95 % interval [{iv[0]:+.1f}, {iv[1]:+.1f}]{unit}"


def paper_claims(headline: dict, path_union: dict, depth: dict[str, dict], profile: str = "") -> list[dict]:
    """One dict per claim: ``claim``, ``paper`` (its number or statement), ``here`` (ours, in
    words with the numbers), ``verdict``.

    A navigation claim's verdict comes from the 95 % Welch t interval over seeds of the
    difference (:mod:`cadence_bullet.analysis.stats`): 'held' (the interval on the claimed side of
    zero), 'contradicted' (on the other), 'inconclusive' (it spans zero, or one seed); 'n/a' where
    the study lacks the policies or networks to test it. The depth networks' claims compare single
    trained networks (no seeds): 'held' or 'contradicted' by the sign alone, and say so.

    Args:
        headline: the headline table (per policy; adaptive ones with ``vs_largest_static``).
        path_union: :func:`cadence_bullet.analysis.report.path_union_saturation`'s result.
        depth: per depth network (slim-I, slim-II, static-A) its ``metrics.json`` (``test`` by width).
        profile: the energy profile that priced the runs (named in the priced claims).
    """
    claims = []
    adaptive = {name: v for name, v in headline.items() if "vs_largest_static" in v}
    for measure, claim, sign in _NAV_CLAIMS:
        if not adaptive:
            claims.append({"claim": claim, "paper": f"{PAPER_HEADLINE[measure]:+.2f} %", "here": "no adaptive and "
                           "static policies to compare", "verdict": "n/a"})
        for name, v in adaptive.items():
            vs = v["vs_largest_static"]
            change, iv = vs[measure], (vs.get("interval") or {}).get(measure)
            if measure == "success":
                here = (f"{vs['success_points']:+.1f} points "
                        f"({_interval((vs.get('interval') or {}).get('success_points'), ' points')})")
                iv = (vs.get("interval") or {}).get("success_points")
            else:
                here = "n/a" if change is None else f"{change:+.1f} % ({_interval(iv, ' %')})"
            if measure in _PRICED:
                here += (f"; priced, not measured: the {profile or 'energy profile'}'s table times the widths "
                         "chosen")
            claims.append({"claim": f"{claim} ({name} against {vs['against']})",
                           "paper": f"{PAPER_HEADLINE[measure]:+.2f} %", "here": here,
                           "verdict": "n/a" if change is None else verdict(iv, sign)})
    null = (path_union or {}).get("random")
    if null:
        lo, hi = null["null_95"]
        obs = null["observed_mean"]
        here = (f"union of all {len(next(iter(path_union['seeds'].values()))['greedy'])} static policies "
                f"{obs:.1f} of {path_union['paths']} paths (mean over seeds); policies solving as many paths at "
                f"random: {null['null_mean']:.1f}, 95 % of draws in [{lo:.1f}, {hi:.1f}]")
        claims.append({"claim": "static networks of different sizes solve different paths: their union solves more "
                                "paths than the same policies would solving paths at random (a union beats the "
                                "best single policy by construction, so that is no test)",
                       "paper": "the union grows until alpha 32 (descending); greedy {256, 8, 4}",
                       "here": here,
                       "verdict": "held" if obs > hi else ("contradicted" if obs < lo else "inconclusive")})
    else:
        claims.append({"claim": "static networks of different sizes solve different paths",
                       "paper": "the union grows until alpha 32 (descending); greedy {256, 8, 4}",
                       "here": "fewer than two static policies", "verdict": "n/a"})
    slim_i, slim_ii = depth.get("slim-I"), depth.get("slim-II")
    static = {int(k.split("-")[1]): v for k, v in depth.items() if k.startswith("static-")}
    if slim_i is not None and static:
        alpha = max(static)
        a, b = slim_i["test"]["1"], static[alpha]["test"]["1"]
        claims.append({"claim": f"at its largest size the slimmable network is at least as accurate as a static "
                                f"network of that size (alpha {alpha}, same training budget)",
                       "paper": "slimmable networks beat static ones at their largest size (test R2)",
                       "here": f"R2 {a['r2']:.4f} against {b['r2']:.4f}; AbsRel {a['abs_rel']:.3f} against "
                               f"{b['abs_rel']:.3f}",
                       "verdict": _verdict(a["r2"] >= b["r2"]) + " (one network each: no interval)"})
    if slim_i is not None and slim_ii is not None:
        a, b = slim_i["test"]["1"], slim_ii["test"]["1"]
        claims.append({"claim": "a wider width range (configuration II) costs accuracy at full width",
                       "paper": "wider rho ranges and more rho values cost accuracy",
                       "here": f"R2 at rho 1: configuration II {b['r2']:.4f}, I {a['r2']:.4f}; AbsRel "
                               f"{b['abs_rel']:.3f} against {a['abs_rel']:.3f}",
                       "verdict": _verdict(b["r2"] < a["r2"]) + " (one network each: no interval)"})
    return claims


def claims_md(claims: list[dict]) -> str:
    lines = ["| claim of the paper | the paper | here | verdict |", "|---|---|---|---|"]
    lines += [f"| {c['claim']} | {c['paper']} | {c['here']} | {c['verdict']} |" for c in claims]
    return "\n".join(lines) + "\n"


def depth_md(depth: dict[str, dict]) -> str:
    """Every depth network's test scores per width."""
    from cadence_bullet.perception.experiments import network_size

    lines = ["| network | size (alpha x rho; floored: equal work) | R2 | R2 without sky | AbsRel | delta < 1.25 | "
             "near AbsRel |", "|---|---|---|---|---|---|---|"]
    for name, m in depth.items():
        for rho, s in sorted(m["test"].items(), key=lambda kv: -float(kv[0])):
            size = f"{network_size(m, rho):.3g}" if m.get("alpha") else rho
            lines.append(f"| {name} | {size} | {s['r2']:.4f} | {s['r2_no_sky']:.3f} | {s['abs_rel']:.3f} | "
                         f"{s['delta1']:.3f} | {s['near_abs_rel']:.3f} |")
    return "\n".join(lines) + "\n"


def _md_to_html(text: str) -> str:
    """The little markdown the reports use: headings, tables, paragraphs."""
    out, table = [], []

    def flush() -> None:
        if table:
            rows = [[html.escape(c.strip()) for c in r.strip().strip("|").split("|")] for r in table
                    if not set(r.replace("|", "").strip()) <= {"-", ":"}]
            out.append("<table><tr>" + "".join(f"<th>{c}</th>" for c in rows[0]) + "</tr>" + "".join(
                "<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in rows[1:]) + "</table>")
            table.clear()

    for line in text.splitlines():
        if line.startswith("|"):
            table.append(line)
            continue
        flush()
        if line.startswith("#"):
            level = len(line) - len(line.lstrip("#"))
            out.append(f"<h{level}>{html.escape(line.lstrip('#').strip())}</h{level}>")
        elif line.strip():
            out.append(f"<p>{html.escape(line)}</p>")
    flush()
    return "\n".join(out)


def study_page(report_dir: str | Path, title: str, setup: str, claims: list[dict], depth: dict[str, dict],
               sections: list[tuple[str, str]] = (), flights: list[dict] = ()) -> None:
    """Write ``claims.md`` and ``index.html`` (the set-up, the claims, the depth networks, the
    navigation report's tables, ``sections`` (title, markdown), every PNG of ``report_dir`` and the
    ``flights`` (``analysis.replay.report_flights``' records, their GIFs in ``report_dir``) inline:
    one file, no external asset) into ``report_dir``."""
    report_dir = Path(report_dir)
    atomic_write_bytes(report_dir / "claims.md", claims_md(claims).encode())
    nav = (report_dir / "report.md").read_text() if (report_dir / "report.md").is_file() else ""
    body = "\n\n".join([f"# {title}", setup, "## The paper's claims here", claims_md(claims),
                        "## Depth networks (test split)", depth_md(depth), "## Navigation (hold-out test paths)", nav]
                       + [f"## {t}\n\n{md}" for t, md in sections])
    figures = "".join(
        f'<figure><img alt="{p.name}" src="data:image/png;base64,{base64.b64encode(p.read_bytes()).decode()}">'
        f"<figcaption>{p.name}</figcaption></figure>" for p in sorted(report_dir.glob("*.png")))
    watched = "".join(
        f'<figure><img alt="{html.escape(f["file"])}" src="data:image/gif;base64,'
        f'{base64.b64encode((report_dir / f["file"]).read_bytes()).decode()}"><figcaption>{html.escape(f["run"])}: '
        f'test path {f["path"]}, {"reached" if f["outcome"] == "success" else "not reached"} in {f["steps"]} steps, '
        f'{f["energy_mJ"]:,.0f} mJ of depth</figcaption></figure>' for f in flights)
    page = ("<!doctype html><html><head><meta charset='utf-8'><title>" + html.escape(title) + "</title><style>"
            "body{font-family:sans-serif;max-width:1100px;margin:auto}table{border-collapse:collapse;margin:1em 0}"
            "td,th{border:1px solid #ccc;padding:3px 6px;font-size:13px}img{max-width:100%}</style></head><body>"
            + _md_to_html(body) + "<h2>Figures</h2>" + figures
            + ("<h2>Flights</h2><p>A successful and a failed test flight of each policy (its first seed): the "
               "camera, the depth it perceived at the width it chose, the map with its track.</p>" + watched
               if flights else "") + "</body></html>")
    atomic_write_bytes(report_dir / "index.html", page.encode())
