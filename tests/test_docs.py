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
