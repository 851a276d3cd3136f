"""Energy profiles: small JSON tables of what one forward pass of the depth network costs.

A profile (schema_version 1) holds device, source, method and rows of network size
(= alpha * rho) with power_mW, latency_ms and energy_mJ; power and energy may be null where a
device cannot measure them. ``EnergyProfile.cost(alpha, rho)`` is exact at table sizes and
piecewise-linear in log(size) between them (so it never overshoots its neighbours); rho = 0 costs
nothing and acquires no image. Profiles are chosen by name (shipped in
``cadence_bullet/energy/profiles`` or written to ``models/energy``) or by path.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from cadence_bullet.errors import ConfigError

SCHEMA_VERSION = 1
SHIPPED = Path(__file__).parent / "profiles"
LOCAL = Path("models") / "energy"
_FIELDS = ("power_mW", "latency_ms", "energy_mJ")


@dataclass(frozen=True)
class Cost:
    """Cost of perceiving once at a width: power (mW), latency (ms), energy (mJ), whether an
    image is acquired. Power or energy is None where the profile's device could not measure it."""

    power_mW: float | None
    latency_ms: float
    energy_mJ: float | None
    acquired: bool


@dataclass(frozen=True)
class EnergyProfile:
    device: str
    source: str
    method: str
    sizes: tuple[float, ...]
    power_mW: tuple[float | None, ...]
    latency_ms: tuple[float, ...]
    energy_mJ: tuple[float | None, ...]
    path: str = ""

    def cost(self, alpha: float, rho: float, size: float | None = None) -> Cost:
        """Cost of one forward pass of a network of size alpha * rho (or of ``size``, where a
        channel floor makes a width do more work: perception.network.priced_size).

        Raises:
            ValueError: the size lies outside the table.
        """
        if rho == 0:
            return Cost(0.0, 0.0, 0.0, acquired=False)
        size = alpha * rho if size is None else float(size)
        lo, hi = self.sizes[0], self.sizes[-1]
        if not lo * (1 - 1e-9) <= size <= hi * (1 + 1e-9):
            raise ValueError(f"network size {size:g} (alpha {alpha:g} x rho {rho:g}) is outside the profile "
                             f"{self.device!r} table [{lo:g}, {hi:g}]")
        return Cost(*(self._interp(getattr(self, f), size) for f in _FIELDS), acquired=True)

    def table_md(self) -> str:
        """The profile as the paper's Table I: one row per network size."""
        fmt = lambda v, d: "n/a" if v is None else f"{v:.{d}f}"  # noqa: E731
        lines = [f"{self.device} ({self.source})", "",
                 "| size (alpha x rho) | power [mW] | latency [ms] | energy [mJ] |", "|---|---|---|---|"]
        lines += [f"| {s:g} | {fmt(p, 0)} | {fmt(t, 2)} | {fmt(e, 1)} |"
                  for s, p, t, e in zip(self.sizes, self.power_mW, self.latency_ms, self.energy_mJ, strict=True)]
        return "\n".join(lines) + "\n"

    def _interp(self, values: tuple, size: float):
        if values[0] is None:
            return None
        for k in range(len(self.sizes)):
            if abs(self.sizes[k] - size) <= 1e-9 * size:
                return float(values[k])
        k = max(i for i in range(len(self.sizes)) if self.sizes[i] < size)
        t = (math.log(size) - math.log(self.sizes[k])) / (math.log(self.sizes[k + 1]) - math.log(self.sizes[k]))
        return float(values[k] + t * (values[k + 1] - values[k]))


def _bad(path, field: str, msg: str) -> ConfigError:
    return ConfigError(f"{path}: {field}: {msg}")


def parse_profile(data: dict, path: str | Path = "<profile>") -> EnergyProfile:
    """Validate a parsed profile; raises ConfigError naming the file and the field."""
    if not isinstance(data, dict):
        raise _bad(path, "(top level)", "expected a JSON object")
    if data.get("schema_version") != SCHEMA_VERSION:
        raise _bad(path, "schema_version", f"expected {SCHEMA_VERSION}, got {data.get('schema_version')!r}")
    for key in ("device", "source", "method"):
        if not isinstance(data.get(key), str):
            raise _bad(path, key, "expected a string")
    rows = data.get("rows")
    if not isinstance(rows, list) or not rows:
        raise _bad(path, "rows", "expected a non-empty list")
    cols: dict[str, list] = {f: [] for f in ("size", *_FIELDS)}
    for i, row in enumerate(rows):
        if not isinstance(row, dict):
            raise _bad(path, f"rows[{i}]", "expected an object")
        for f in cols:
            v = row.get(f)
            nullable = f in ("power_mW", "energy_mJ")
            if v is None and nullable:
                cols[f].append(None)
                continue
            positive = f in ("size", "latency_ms")
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0 or (
                    positive and v <= 0):
                kind = ("positive" if positive else "non-negative") + (" number or null" if nullable else " number")
                raise _bad(path, f"rows[{i}].{f}", f"expected a {kind}, got {v!r}")
            cols[f].append(float(v))
    order = sorted(range(len(rows)), key=lambda i: cols["size"][i])
    sizes = [cols["size"][i] for i in order]
    if len(set(sizes)) != len(sizes):
        raise _bad(path, "rows", "network sizes must be unique")
    for f in ("power_mW", "energy_mJ"):
        if len({v is None for v in cols[f]}) > 1:
            raise _bad(path, f"rows[*].{f}", "must be null in every row or in none")
    return EnergyProfile(data["device"], data["source"], data["method"], tuple(sizes),
                         *(tuple(cols[f][i] for i in order) for f in _FIELDS), path=str(path))


def load_profile(name_or_path: str | Path) -> EnergyProfile:
    """A profile by name (shipped, or under models/energy) or by path to a JSON file."""
    p = Path(name_or_path)
    candidates = [p] if p.suffix == ".json" else [SHIPPED / f"{p}.json", LOCAL / f"{p}.json"]
    for c in candidates:
        if c.is_file():
            try:
                data = json.loads(c.read_text())
            except ValueError as e:
                raise ConfigError(f"{c}: not valid JSON (truncated or corrupt?): {e}") from None
            return parse_profile(data, c)
    known = sorted({q.stem for d in (SHIPPED, LOCAL) if d.is_dir() for q in d.glob("*.json")})
    raise ConfigError(f"energy profile {str(name_or_path)!r} not found (known: {', '.join(known)}; or give a path)")
