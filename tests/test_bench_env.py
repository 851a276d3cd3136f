"""The env benchmark's observations (cadence_bullet.bench.env; the benchmark itself needs the quick
data and runs by hand)."""

from cadence_bullet.bench.env import observation_variants
from cadence_bullet.config import get_preset


def test_the_env_benchmark_compares_the_quick_defaults_with_two_lighter_observations():
    """The route variant is the quick defaults; the map and no-map variants are valid presets (the
    route teacher, which needs the route in the observation, becomes A*)."""
    quick = get_preset("quick")
    v = observation_variants(quick)
    assert v["route"] == quick
    assert v["map"].nav.map_in_obs and not v["map"].nav.map_plan_in_obs and v["map"].nav.map_range_sensor
    assert not (v["no_map"].nav.map_in_obs or v["no_map"].nav.map_range_sensor)
    assert v["map"].warm_start.expert == v["no_map"].warm_start.expert == "planner"
    assert v["no_map"].dqn == quick.dqn  # the same training set-up: only the observation differs
