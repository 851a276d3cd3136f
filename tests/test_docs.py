"""The README and docs/ say what is true now: generated blocks match their committed files, every
file a page links to exists, the README stays a five-minute read, no page narrates history."""

import re

from cadence_bullet.docs import BLOCKS, PAGES, REPO, refresh

DOCS = ["README.md", *sorted(p.relative_to(REPO).as_posix() for p in (REPO / "docs").glob("*.md"))]


def test_every_generated_block_matches_the_file_it_is_written_from():
    for page in PAGES:
        text = (REPO / page).read_text()
        assert refresh(text)[1] == [], f"{page}: stale blocks; run python -m cadence_bullet.docs"
    used = {name for page in PAGES for name in BLOCKS if f"<!-- {name}:begin -->" in (REPO / page).read_text()}
    assert used == set(BLOCKS)  # every generator has a page


def test_a_stale_block_is_found():
    text = "<!-- depth-network:begin -->\n| 1 (73.3) | 0.999 |\n<!-- depth-network:end -->\n"
    assert refresh(text)[1] == ["depth-network"]


def test_every_linked_file_exists():
    for page in DOCS:
        base = (REPO / page).parent
        for target in re.findall(r"\]\(([^)#\s]+)\)", (REPO / page).read_text()):
            if "://" not in target:
                assert (base / target).exists(), f"{page} links to {target}, which is not there"


def test_the_readme_is_a_users_guide():
    readme = (REPO / "README.md").read_text()
    assert len(readme.splitlines()) <= 250
    for heading in ("## Two commands", "## Using the env from Python", "## Stages", "## Presets", "## Results"):
        assert heading in readme


def test_no_page_narrates_rounds():
    words = re.compile(r"\b(this round|last round|previous round|rounds ago|the model before|before this change)\b",
                       re.I)
    for page in DOCS:
        hits = words.findall((REPO / page).read_text())
        assert not hits, f"{page}: {hits[:3]}"


def test_every_config_key_has_a_meaning_on_the_configuration_page():
    import dataclasses

    from cadence_bullet.config import Preset
    from cadence_bullet.docs import _field_docs

    for section in dataclasses.fields(Preset):
        cls = type(getattr(Preset(), section.name))
        if dataclasses.is_dataclass(cls):
            missing = {f.name for f in dataclasses.fields(cls)} - set(_field_docs(cls))
            assert not missing, f"{section.name}: no docstring under {sorted(missing)} (config.py)"


def test_the_study_headline_gives_each_policy_its_spread_and_the_adaptive_one_its_interval(tmp_path):
    """study_headline (the README's block once the quick study's results are committed) on a results
    folder of three static and three adaptive seeds: the means, the difference against the largest
    static pipeline with its interval, the baselines with their path counts."""
    from cadence_bullet.analysis import results
    from cadence_bullet.docs import study_headline
    from tests.analysis.test_results import _run

    paths = [{"world": "tiny-7", "path": i, "success": i % 2 == 0} for i in range(9)]
    runs = [_run(f"{m}-s{s}", m, s, success + 0.01 * s, energy, paths)
            for m, success, energy in (("static", 0.50, 40.0), ("adaptive", 0.60, 10.0)) for s in range(3)]
    for r in runs:
        r["summary"]["paths"] = len(paths)
    base = {"astar": {"success_rate": 1.0, "success_per_level": {"0": 1.0}, "mean_energy_mJ": 0.0, "paths": 9}}
    results.write_results(tmp_path, runs, base, command=["cadence", "report"], profile="jetson-orin-nano")
    text = study_headline(str(tmp_path))
    assert "every world's 9 hold-out test paths" in text
    assert "| static network 8 | 3 | 51.0 +- 0.8 % | 40 mJ |  |" in text
    # +10 points on every seed, over spreads of 0.8 on both sides (Welch: not paired); energy -75 % on every seed
    assert ("| adaptive 1/0.5 | 3 | 61.0 +- 0.8 % | 10 mJ | success +10.0 points [+7.7, +12.3], energy -75.0 % "
            "[-75.0, -75.0] |") in text
    assert "| astar (baseline, 9 paths) | | 100.0 % | 0 mJ | |" in text
