import pytest

from cadence_bullet.config import PRESETS, ValidationConfig, apply_overrides, get_preset, load_config, validation_select
from cadence_bullet.errors import ConfigError


def test_presets_have_the_issue_sizes():
    assert get_preset("tiny").world.size_m == 48
    assert get_preset("quick").world.size_m == 160 and get_preset("quick").world.grid_res_m == 2
    paper = get_preset("paper")
    assert paper.world.size_m == 480 and paper.world.grid_res_m == 1
    assert (paper.camera.width_px, paper.camera.height_px, paper.camera.hfov_deg) == (256, 144, 90)
    assert len(paper.drone.move_magnitudes_m) == 6 and len(get_preset("quick").drone.move_magnitudes_m) == 5
    assert all(p.world.flight_alt_m == 4.0 for p in PRESETS.values())


def test_unknown_preset_names_the_known_ones():
    with pytest.raises(ConfigError, match="unknown preset 'huge'.*tiny, quick, paper"):
        get_preset("huge")


def test_yaml_overrides_apply_and_coerce(tmp_path):
    f = tmp_path / "o.yaml"
    f.write_text("world:\n  size_m: 96\ncamera:\n  width_px: 128\ndrone:\n  move_magnitudes_m: [2, 4]\n")
    cfg = load_config("quick", f)
    assert cfg.world.size_m == 96.0 and cfg.camera.width_px == 128
    assert cfg.drone.move_magnitudes_m == (2.0, 4.0)
    assert get_preset("quick").world.size_m == 160  # presets are not mutated


def test_unknown_key_is_named(tmp_path):
    f = tmp_path / "o.yaml"
    f.write_text("world:\n  sizem: 96\n")
    with pytest.raises(ConfigError, match=r"o.yaml: unknown config key 'world.sizem'"):
        load_config("quick", f)


@pytest.mark.parametrize("overrides, match", [
    ({"world": {"size_m": "big"}}, "world.size_m: expected a number"),
    ({"world": {"size_m": 161.0}}, "multiple of grid_res_m"),
    ({"camera": {"depth_kind": "radial"}}, "camera.depth_kind"),
    ({"camera": {"width_px": 2.5}}, "camera.width_px: expected an integer"),
    ({"world": 3}, "world: expected a mapping"),
    ({"dqn": {"n_envs": 0}}, "dqn sizes must be > 0"),
    ({"dqn": {"cnn_channels": [16, 0, 32]}}, "dqn sizes must be > 0"),
    ({"dqn": {"q_head": "branching"}}, "dqn.q_head"),
    ({"mde": {"activation": "tanh"}}, "mde.activation must be one of auto, relu, selu"),
    ({"warm_start": {"expert": "oracle"}}, r"warm_start.expert: expected one of .*got 'oracle'"),
])
def test_bad_values_are_rejected(overrides, match):
    with pytest.raises(ConfigError, match=match):
        apply_overrides(get_preset("quick"), overrides)


def test_bad_yaml_is_one_clear_error(tmp_path):
    f = tmp_path / "o.yaml"
    f.write_text("world: [unclosed\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config("quick", f)
    with pytest.raises(ConfigError, match="config file not found"):
        load_config("quick", tmp_path / "missing.yaml")


def test_flags_map_to_config_keys_in_one_table():
    from cadence_bullet.cli import FLAG_KEYS, build_parser, flag_overrides
    from cadence_bullet.config import load_config

    args = build_parser().parse_args(["train", "--preset", "tiny", "--world", "w", "--out", "r", "--rhos", "1,1/4,0",
                                      "--timesteps", "123"])
    over = flag_overrides(args.stage_key, args)
    assert over == {"nav": {"rhos": [1.0, 0.25, 0.0], "initial_rho": 1.0}, "dqn": {"total_timesteps": 123}}
    cfg = load_config("tiny", overrides=over)
    assert cfg.nav.rhos == (1.0, 0.25, 0.0) and cfg.dqn.total_timesteps == 123
    for stage, table in FLAG_KEYS.items():  # every key names a real config field
        for key in table.values():
            section, field = key.split(".")
            assert hasattr(getattr(cfg, section), field), (stage, key)


def test_default_folders_in_one_place(capsys):
    from cadence_bullet import folders

    assert folders.main(["paths", "quick", "7"]) == 0
    assert capsys.readouterr().out.strip() == "worlds/quick-7/paths"
    assert folders.main(["nothing", "quick", "7"]) == 2


def test_replay_ratio_of_the_training_set_ups():
    """Transitions sampled per environment transition: the quick defaults (16 envs, batch 256 every
    4 steps of each) and the paper preset's one env with batch 32 every 4 steps."""
    assert get_preset("quick").dqn.replay_ratio == 256 / (4 * 16) == 4
    paper = get_preset("paper").dqn
    assert paper.replay_ratio == 8 and paper.n_envs == 1 and paper.cnn_channels == (32, 64, 64)


def test_validation_select_by_mode_follows_who_chooses_the_width():
    """'by_mode' selects by success where the width is fixed and by return (which prices the
    widths' energy) where the policy chooses it; the other values are what they say."""
    assert [validation_select("by_mode", m) for m in ("ground_truth", "static", "adaptive")] == \
        ["success", "success", "return"]
    assert validation_select("success", "adaptive") == "success" and validation_select("return", "static") == "return"
    with pytest.raises(ConfigError, match="validation.select 'best'"):
        ValidationConfig(select="best")


def test_quick_navigates_with_the_perceived_map_and_the_paper_keeps_its_observation():
    quick, paper = get_preset("quick"), get_preset("paper")
    assert quick.nav.map_in_obs and quick.nav.map_plan_in_obs and quick.nav.mask_blocked_moves
    assert quick.warm_start.expert == "route" and quick.nav.map_occupancy == "evidence"
    assert not (paper.nav.map_in_obs or paper.nav.map_plan_in_obs or paper.nav.mask_blocked_moves)
    assert paper.warm_start.demo_paths == 0


def test_the_documented_configs_load_and_memoryless_turns_every_map_switch_off():
    """docs/configs/*.yaml are what docs/ablations.md trains with: each loads on quick, and the
    memoryless one is the quick preset with the map, its route and their teacher off."""
    from pathlib import Path

    configs = sorted((Path(__file__).parents[1] / "docs" / "configs").glob("*.yaml"))
    assert {c.name for c in configs} >= {"map-route.yaml", "memoryless.yaml"}
    loaded = {c.name: load_config("quick", c) for c in configs}
    nav, start = loaded["memoryless.yaml"].nav, loaded["memoryless.yaml"].warm_start
    assert not (nav.map_in_obs or nav.map_plan_in_obs or nav.mask_blocked_moves or nav.map_range_sensor)
    assert start.expert == "planner" and loaded["map-route.yaml"].nav.map_plan_in_obs
