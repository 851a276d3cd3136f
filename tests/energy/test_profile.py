import json

import numpy as np
import pytest

from cadence_bullet.cli import main
from cadence_bullet.energy.profile import SHIPPED, load_profile, parse_profile
from cadence_bullet.errors import ConfigError


@pytest.fixture(scope="module")
def jetson():
    return load_profile("jetson-orin-nano")


def test_shipped_table_is_the_papers(jetson):
    assert jetson.sizes == (1, 2, 4, 8, 16, 32, 64, 128, 256)
    c = jetson.cost(256, 1.0)
    assert (c.power_mW, c.latency_ms, c.energy_mJ, c.acquired) == (17740, 117.1, 2078.1, True)
    assert jetson.cost(256, 0.125).energy_mJ == 83.9  # size 32
    assert jetson.cost(256, 1 / 64).energy_mJ == 34.1  # size 4


def test_between_sizes_is_log_interpolated_and_monotone(jetson):
    mid = jetson.cost(96, 1.0)  # between 64 and 128: half way in log2 is 90.5
    assert 196.4 < mid.energy_mJ < 550.0 and 11.0 < mid.latency_ms < 30.0
    assert jetson.cost(64 * 2**0.5, 1.0).energy_mJ == pytest.approx((196.4 + 550.0) / 2)
    energies = [jetson.cost(s, 1.0).energy_mJ for s in (1, 1.5, 3, 6, 12, 24, 48, 96, 192, 256)]
    assert energies == sorted(energies)


def test_rho_zero_costs_nothing_and_acquires_nothing(jetson):
    c = jetson.cost(256, 0.0)
    assert (c.power_mW, c.latency_ms, c.energy_mJ, c.acquired) == (0.0, 0.0, 0.0, False)


def test_outside_the_table_is_an_error(jetson):
    with pytest.raises(ValueError, match="outside the profile"):
        jetson.cost(512, 1.0)
    with pytest.raises(ValueError, match="outside the profile"):
        jetson.cost(256, 1 / 512)


@pytest.mark.parametrize("edit, match", [
    (lambda d: d.update(schema_version=2), "schema_version: expected 1"),
    (lambda d: d.pop("rows"), "rows: expected a non-empty list"),
    (lambda d: d["rows"][3].update(latency_ms=-1), r"rows\[3\].latency_ms: expected a positive number"),
    (lambda d: d["rows"][0].update(energy_mJ="lots"), r"rows\[0\].energy_mJ: expected a non-negative number or null"),
    (lambda d: d["rows"][0].update(power_mW=None), r"power_mW: must be null in every row or in none"),
    (lambda d: d["rows"][1].update(size=1), "sizes must be unique"),
    (lambda d: d.update(device=3), "device: expected a string"),
])
def test_malformed_profiles_name_the_field(tmp_path, edit, match):
    data = json.loads((SHIPPED / "jetson-orin-nano.json").read_text())
    edit(data)
    f = tmp_path / "bad.json"
    f.write_text(json.dumps(data))
    with pytest.raises(ConfigError, match=match) as e:
        load_profile(f)
    assert str(f) in str(e.value)


def test_unknown_name_and_broken_json(tmp_path):
    with pytest.raises(ConfigError, match="not found .*jetson-orin-nano"):
        load_profile("raspberry-pi")
    f = tmp_path / "t.json"
    f.write_text('{"schema_version": 1, "rows": [')
    with pytest.raises(ConfigError, match="not valid JSON"):
        load_profile(f)
    with pytest.raises(ConfigError, match="expected a JSON object"):
        parse_profile([], f)


def _monitor(packages: list[int], fail: Exception | None = None):
    """A stand-in ZeusMonitor that sees ``packages`` (RAPL) and no GPU or SoC, gaining
    2 J of package and 0.5 J of DRAM energy per window; or that raises ``fail`` when started."""
    import types

    class FakeMonitor:
        def __init__(self, gpu_indices, cpu_indices, sync_execution_with):
            if fail is not None:
                raise fail
            self.gpu_indices, self.cpu_indices = [], list(packages)
            self.soc = type("EmptySoC", (), {})()
            self.open = set()

        def begin_window(self, key, sync_execution=True):
            self.open.add(key)

        def end_window(self, key, sync_execution=True):
            self.open.remove(key)
            return types.SimpleNamespace(gpu_energy={}, cpu_energy={0: 2.0}, dram_energy={0: 0.5}, soc_energy=None)

    return FakeMonitor


@pytest.mark.parametrize("meter", ["none", "rapl"])
def test_benchmark_writes_a_valid_profile_with_null_power_only_where_no_meter_reads(tmp_path, capsys, monkeypatch,
                                                                                    meter):
    import zeus.monitor

    monkeypatch.setattr(zeus.monitor, "ZeusMonitor", _monitor([] if meter == "none" else [0]))
    out = tmp_path / "local.json"
    assert main(["mde", "bench", "--alpha", "16", "--rhos", "1,0.5", "--images", "2", "--height", "36",
                 "--width", "64", "--warmup", "1", "--repeats", "2", "--out", str(out)]) == 0
    prof = load_profile(out)
    assert prof.sizes == (8.0, 16.0) and all(t > 0 for t in prof.latency_ms)
    data = json.loads(out.read_text())
    assert [r["passes"] for r in data["rows"]] == [4, 4]
    printed = capsys.readouterr().out
    if meter == "none":
        assert "no power source" in printed
        assert prof.power_mW == (None, None) and prof.energy_mJ == (None, None)
    else:  # 2.5 J a pass, measured, and a power beside it (per pass: energy over that pass's time)
        assert "CPU package 0 (RAPL)" in printed and prof.energy_mJ == (2500.0, 2500.0)
        assert all(p > 0 for p in prof.power_mW)
    assert out.with_suffix(".md").read_text().startswith("Device:") and out.with_suffix(".png").stat().st_size > 0
    assert prof.cost(16, 0.5).latency_ms == prof.latency_ms[0]
    assert main(["mde", "bench", "--alpha", "12", "--out", str(tmp_path / "other.json")]) == 2


def test_profile_is_chosen_in_the_config(tmp_path):
    from cadence_bullet.config import load_config

    assert load_profile(load_config("quick").energy.profile).device == "NVIDIA Jetson Orin Nano"
    f = tmp_path / "o.yaml"
    f.write_text(f"energy:\n  profile: {SHIPPED / 'jetson-orin-nano.json'}\n")
    assert load_profile(load_config("quick", f).energy.profile).sizes[-1] == 256


def test_zeus_meter_turns_windows_into_energy_per_pass(monkeypatch):
    """A stand-in ZeusMonitor whose RAPL package counter gains 2 J and DRAM 0.5 J per window: every
    pass is priced at 2,500 mJ."""
    import zeus.monitor

    from cadence_bullet.energy.benchmark import benchmark, find_power_meter
    from cadence_bullet.perception.network import SlimmableDepthNet

    monkeypatch.setattr(zeus.monitor, "ZeusMonitor", _monitor([0]))
    meter, note = find_power_meter("cpu")
    assert note == "Zeus: CPU package 0 (RAPL)"
    images = np.zeros((2, 36, 64, 3), np.uint8)
    (r,) = benchmark([(SlimmableDepthNet(16, (1.0,)), 1.0)], images, warmup=1, repeats=1, meter=meter)
    assert r.energy_mj == [2500.0, 2500.0] and not meter.monitor.open


@pytest.mark.parametrize("fail,note", [
    (None, "no power source: Zeus finds no readable RAPL zone and no Jetson or other SoC on this machine"),
    (PermissionError("/sys/class/powercap: permission denied"),
     "no power source: Zeus could not start (PermissionError: /sys/class/powercap: permission denied)")])
def test_without_a_power_source_the_reason_is_given(monkeypatch, fail, note):
    import zeus.monitor

    from cadence_bullet.energy.benchmark import find_power_meter

    monkeypatch.setattr(zeus.monitor, "ZeusMonitor", _monitor([], fail))
    assert find_power_meter("cpu") == (None, note)
