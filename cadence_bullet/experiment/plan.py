"""What the paper's study trains for a preset: the depth networks, the policies, and one trial
per (policy, seed), each with its folder. Pure: nothing here runs or writes.

Folders (``out`` is ``runs/experiment-PRESET`` by default)::

    worlds/PRESET-S, caches/..., datasets/PRESET-SEED   the data stages' default folders (shared)
    OUT/models/slim-I, slim-II, static-A                 the depth networks
    OUT/policies/POLICY-sSEED                            one training run per trial
    OUT/tune/                                            Ray Tune's experiment state
    OUT/report/                                          the navigation report over every run
    OUT/experiment.json                                  the plan and each trial's outcome
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from cadence_bullet import folders
from cadence_bullet.config import MDEConfig, Preset, apply_overrides
from cadence_bullet.perception.experiments import configuration_ii, static_sizes


@dataclass(frozen=True)
class DepthModel:
    """A depth network the study trains: ``name`` (slim-I, slim-II, static-A), its training config."""

    name: str
    mde: MDEConfig
    folder: Path


@dataclass(frozen=True)
class Policy:
    """One navigation policy of the study, trained once per seed.

    ``mode`` and ``static_rho`` as :func:`cadence_bullet.nav.train.train_policy` takes them, ``rhos``
    the adaptive widths (``nav.rhos``), ``model`` the :class:`DepthModel` whose cached predictions it
    sees (None: ground-truth depth)."""

    name: str
    family: str
    mode: str
    static_rho: float = 1.0
    rhos: tuple[float, ...] = ()
    model: str | None = None

    def preset(self, cfg: Preset) -> Preset:
        """``cfg`` with this policy's widths (an adaptive policy starts at its largest)."""
        if self.mode != "adaptive":
            return cfg
        return apply_overrides(cfg, {"nav": {"rhos": list(self.rhos), "initial_rho": max(self.rhos)}})


@dataclass(frozen=True)
class Plan:
    cfg: Preset
    seeds: tuple[int, ...]
    out: Path
    world_seeds: tuple[int, ...]
    """The policies' worlds (``nav.world_seeds``, or the preset's seed alone)."""
    models: tuple[DepthModel, ...]
    policies: tuple[Policy, ...]

    @property
    def worlds(self) -> tuple[Path, ...]:
        return tuple(folders.world(self.cfg.name, s) for s in self.world_seeds)

    @property
    def dataset_world(self) -> Path:
        """The world whose RGB-D data set trains every depth network (the preset's seed)."""
        return folders.world(self.cfg.name, self.cfg.seed)

    @property
    def dataset(self) -> Path:
        return folders.dataset(self.dataset_world)

    def model(self, name: str) -> DepthModel:
        return next(m for m in self.models if m.name == name)

    def run_dir(self, policy: Policy, seed: int) -> Path:
        return self.out / "policies" / f"{policy.name}-s{seed}"

    def trials(self) -> list[tuple[Policy, int]]:
        """Every (policy, seed), seed by seed: a partly finished study has whole seeds first."""
        return [(p, s) for s in self.seeds for p in self.policies]


def _width(rho: float) -> str:
    return f"{rho:g}"


def plan_experiment(cfg: Preset, out: str | Path | None = None) -> Plan:
    """The study ``cfg.experiment`` asks for (its seeds, its policy families) on ``cfg``'s worlds."""
    e, m = cfg.experiment, cfg.mde
    out = Path(out) if out is not None else Path("runs") / f"experiment-{cfg.name}"
    families = set(e.policies)
    models = [DepthModel("slim-I", m, out / "models" / "slim-I")]
    if "adaptive_II" in families:
        models.append(DepthModel("slim-II", configuration_ii(m, e.rhos_ii), out / "models" / "slim-II"))
    if "static_networks" in families:
        models += [DepthModel(f"static-{a}", dataclasses.replace(m, alpha=a, rhos=(1.0,)),
                              out / "models" / f"static-{a}") for a in static_sizes(m.alpha)]
    if not families & {"slimmable_static", "adaptive_I"}:
        models = models[1:]
    policies = []
    if "ground_truth" in families:
        policies.append(Policy("ground-truth", "ground_truth", "ground_truth"))
    if "static_networks" in families:
        policies += [Policy(f"static-net-{a}", "static_networks", "static", 1.0, model=f"static-{a}")
                     for a in sorted(static_sizes(m.alpha), reverse=True)]
    if "slimmable_static" in families:
        policies += [Policy(f"static-rho{_width(r)}", "slimmable_static", "static", r, model="slim-I")
                     for r in sorted(m.rhos, reverse=True)]
    if "adaptive_I" in families:
        policies.append(Policy("adaptive-I", "adaptive_I", "adaptive", rhos=tuple(cfg.nav.rhos), model="slim-I"))
    if "adaptive_II" in families:
        policies.append(Policy("adaptive-II", "adaptive_II", "adaptive", rhos=tuple(e.rhos_ii) + (0.0,),
                               model="slim-II"))
    return Plan(cfg, tuple(e.seeds), out, tuple(cfg.nav.world_seeds or (cfg.seed,)), tuple(models), tuple(policies))
