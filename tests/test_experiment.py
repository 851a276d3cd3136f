"""The paper's whole study as one command (cadence_bullet.experiment): the plan, the tiny study end
to end on a local Ray instance and its resume, the data stages as Ray tasks."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cadence_bullet.config import MDEConfig, apply_overrides, get_preset
from cadence_bullet.experiment.plan import plan_experiment
from cadence_bullet.nav.baselines import BASELINES, MAP_BASELINES
from cadence_bullet.perception.network import SlimmableDepthNet


def test_plan_has_every_policy_of_the_paper_once_per_seed():
    cfg = apply_overrides(get_preset("tiny"), {"experiment": {"seeds": [0, 3]}})
    plan = plan_experiment(cfg, "out")
    assert [m.name for m in plan.models] == ["slim-I", "slim-II", "static-8", "static-16"]
    assert plan.model("slim-II").mde.rhos == (1.0, 1 / 8, 1 / 16) and plan.model("static-8").mde.alpha == 8
    assert plan.model("slim-II").mde.min_channels == 1  # the paper's rule: ``auto`` resolves to SELU
    assert SlimmableDepthNet.from_config(plan.model("slim-II").mde).activation == "selu"
    assert all(plan.model(f"static-{a}").mde.rhos == (1.0,) for a in (8, 16))
    names = [p.name for p in plan.policies]
    assert names == ["ground-truth", "static-net-16", "static-net-8", "static-rho1", "static-rho0.5",
                     "static-rho0.25", "static-rho0.125", "adaptive-I", "adaptive-II"]
    adaptive_ii = plan.policies[-1]
    assert adaptive_ii.model == "slim-II" and adaptive_ii.rhos == (1.0, 1 / 8, 1 / 16, 0.0)
    assert adaptive_ii.preset(cfg).nav.rhos == adaptive_ii.rhos and adaptive_ii.preset(cfg).nav.initial_rho == 1.0
    assert plan.policies[1].model == "static-16" and plan.policies[1].static_rho == 1.0
    trials = plan.trials()
    assert len(trials) == 2 * len(names) and {s for _, s in trials} == {0, 3}
    assert len({plan.run_dir(p, s) for p, s in trials}) == len(trials)  # a folder per trial


def test_plan_trains_only_the_networks_its_policies_see():
    cfg = apply_overrides(get_preset("tiny"), {"experiment": {"policies": ["ground_truth", "adaptive_II"]}})
    plan = plan_experiment(cfg, "out")
    assert [m.name for m in plan.models] == ["slim-II"]
    assert [p.name for p in plan.policies] == ["ground-truth", "adaptive-II"]
    assert [m.name for m in plan_experiment(apply_overrides(cfg, {"experiment": {"policies": ["ground_truth"]}}))
            .models] == []


def test_unknown_policy_family_is_one_error_line(capsys):
    from cadence_bullet.cli import main

    assert main(["experiment", "--preset", "tiny", "--policies", "static,adaptive_I", "--no-ray"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "experiment.policies: unknown ['static']" in err[0]


@pytest.fixture(scope="module")
def local_ray():
    from cadence_bullet.experiment.cluster import start_ray

    ray = start_ray(num_cpus=2)
    yield ray
    ray.shutdown()


@pytest.mark.slow
def test_data_stage_jobs_as_ray_tasks_write_the_same_bytes(tmp_path, tiny_world, tiny_cfg, local_ray):
    """Collection, cache and predictions: each job writes its own shard wherever it runs."""
    from cadence_bullet.data.cache import build_cache
    from cadence_bullet.data.collect import collect_rgbd
    from cadence_bullet.data.shards import job_executor
    from cadence_bullet.experiment.cluster import ray_job_executor
    from cadence_bullet.perception.predict import predict_into_cache
    from cadence_bullet.perception.train import train_mde

    cfg = apply_overrides(tiny_cfg, {"collect": {"workers": 1}, "cache": {"workers": 1}})
    collect_rgbd(tiny_world, tmp_path / "local" / "data", cfg, 7, progress=False)
    build_cache(tiny_world, tmp_path / "local" / "cache", cfg, progress=False)
    model = tmp_path / "model"
    train_mde(tmp_path / "local" / "data", model, MDEConfig(alpha=8, epochs=1, batch_size=8, bn_calibration_images=0),
              progress=False, log=lambda m: None)
    predict_into_cache(tmp_path / "local" / "cache", model, progress=False)
    with job_executor(ray_job_executor()):
        collect_rgbd(tiny_world, tmp_path / "ray" / "data", cfg, 7, progress=False)
        build_cache(tiny_world, tmp_path / "ray" / "cache", cfg, progress=False)
        predict_into_cache(tmp_path / "ray" / "cache", model, progress=False)
    local = {p.relative_to(tmp_path / "local"): p.read_bytes() for p in (tmp_path / "local").rglob("*.npy")}
    on_ray = {p.relative_to(tmp_path / "ray"): p.read_bytes() for p in (tmp_path / "ray").rglob("*.npy")}
    assert len(local) > 4 and local.keys() == on_ray.keys()
    chunks = len(list((tmp_path / "local" / "cache").glob("chunks/*.rgb.npy")))
    assert sum(".pred-" in k.name for k in local) == 4 * chunks  # four widths per chunk
    assert all(local[k] == on_ray[k] for k in local)


@pytest.mark.slow
def test_tiny_study_runs_end_to_end_on_local_ray_and_resumes(tmp_path, monkeypatch, tiny_cfg, local_ray):
    """Every family, one seed, fewer RL steps (the families' wiring is what is tested, not their
    learning); a second call trains nothing again and writes the same report numbers."""
    from cadence_bullet.experiment.run import run_experiment

    monkeypatch.chdir(tmp_path)  # the data stages' default folders (worlds/, caches/, ...) go here
    cfg = apply_overrides(tiny_cfg, {"dqn": {"total_timesteps": 200}, "dqfd": {"dqfd_pretrain_steps": 10},
                                     "experiment": {"baseline_paths": 12}})
    lines = []
    record = run_experiment(cfg, "runs/experiment-tiny", log=lines.append)
    plan = plan_experiment(cfg, "runs/experiment-tiny")
    assert len(record["trials"]) == len(plan.policies) == 9
    assert all(t["error"] is None for t in record["trials"])
    results = {t["run"]: t["result"] for t in record["trials"]}
    for p, s in plan.trials():
        run = plan.run_dir(p, s)
        test = json.loads((run / "test.json").read_text())["summary"]  # each trial reports its own run's test
        assert results[str(run.resolve())]["success_rate"] == test["success_rate"] == sum(
            r["success"] for r in json.loads((run / "test.json").read_text())["paths"]) / test["paths"]
        config = json.loads((run / "config.json").read_text())
        assert config["mode"] == p.mode and config["static_rho"] == p.static_rho
        if p.model is not None:  # each policy sees its own network's predictions
            assert config["inputs"]["predictions"] == record["models"][p.model]["predictions"]
        assert not list(run.glob("replay_buffer*.pkl"))  # only a resume needs it, and the trial is over
    assert "adaptive-II" in plan.run_dir(plan.policies[-1], 0).name
    report = json.loads(Path("runs/experiment-tiny/report/report.json").read_text())
    table = report["headline"]
    assert {"static network 16", "static network 8", "static rho 0.125", "adaptive 1/0.5/0.25/0.125/0",
            "adaptive 1/0.125/0.0625/0"} <= set(table)
    # the largest static pipeline: size 16, the separately trained network before the slimmable at rho 1
    assert table["adaptive 1/0.125/0.0625/0"]["vs_largest_static"]["against"] == "static network 16"
    assert table["static network 8"]["size"] == 8 and table["static rho 0.5"]["size"] == 8
    # every baseline on the same 12 test paths, the perceived-map planners also on each width's estimate
    base = report["baselines"]
    assert set(base) == set(BASELINES) | {f"{b} at rho {r:g}" for b in MAP_BASELINES for r in cfg.mde.rhos}
    assert {s["paths"] for s in base.values()} == {12} and base["astar"]["success_rate"] == 1.0
    assert base["map_route at rho 0.125"]["mean_energy_mJ"] < base["map_route at rho 1"]["mean_energy_mJ"]
    # static networks of sizes 16 and 8 spend the profile's energy of their own size per acquisition
    e16, e8 = (table[f"static network {a}"]["energy"]["mean"] / table[f"static network {a}"]["acquisitions"]["mean"]
               for a in (16, 8))
    assert e16 > e8 > 0
    page = Path("runs/experiment-tiny/report/index.html").read_text()
    assert "Energy profile: jetson-orin-nano (file sha256 " in page and "<td>256</td><td>17740</td>" in page
    for figure in ("depth_r2_curves.png", "depth_examples.png", "success_energy.png", "path_union.png"):
        assert f'alt="{figure}"' in page
    images, links = _page_assets(page)  # one file: every image inline and whole, every link there
    assert all(data[:4] in (b"\x89PNG", b"GIF8") for data in images.values()) and not links
    flights = [name for name in images if name.startswith("flight-")]
    assert flights and all(name.endswith(("-success.gif", "-failure.gif")) for name in flights)
    assert {f"flight-{plan.run_dir(p, 0).name}-success.gif" for p in plan.policies} & set(flights)
    # the study's results folder gives the same headline, path union and claims from its JSON alone
    from cadence_bullet.analysis.results import results_tables

    tables = json.loads(json.dumps(results_tables("runs/experiment-tiny/report/results")))  # as report.json has it
    assert tables["headline"] == table and tables["path_union"] == report["path_union"]
    assert tables["claims"] == record["claims"]
    assert sum(p.stat().st_size for p in Path("runs/experiment-tiny/report/results").rglob("*.json")) < 100_000
    latest = json.loads(Path("caches/tiny-7/manifest.json").read_text())["latest_predictions"]
    assert latest == record["models"]["slim-I"]["predictions"]  # the default network stays the latest

    tests_before = {p: p.stat().st_mtime_ns for p in Path("runs/experiment-tiny/policies").glob("*/test.json")}
    again = run_experiment(cfg, "runs/experiment-tiny", log=lines.append)
    assert {p: p.stat().st_mtime_ns for p in tests_before} == tests_before  # nothing trained or tested again
    assert [t["result"]["success_rate"] for t in again["trials"]] == [t["result"]["success_rate"]
                                                                       for t in record["trials"]]
    assert json.loads(Path("runs/experiment-tiny/report/report.json").read_text())["headline"] == table


def _page_assets(page: str) -> tuple[dict[str, bytes], list[str]]:
    """The images of an HTML page by alt text, decoded from their data: URIs (an image that is not
    inline fails), and the links it holds that are not in-page anchors."""
    import base64
    from html.parser import HTMLParser

    images, links = {}, []

    class Assets(HTMLParser):
        def handle_starttag(self, tag, attrs):
            a = dict(attrs)
            if tag == "img":
                kind, _, data = a["src"].partition(";base64,")
                assert kind in ("data:image/png", "data:image/gif"), a["src"][:60]
                images[a["alt"]] = base64.b64decode(data, validate=True)
            elif tag in ("a", "link", "script") and not (a.get("href") or "#").startswith("#"):
                links.append(a.get("href") or a.get("src"))

    Assets().feed(page)
    return images, links


def test_ray_that_cannot_start_is_one_line_that_says_how_to_run_locally(monkeypatch):
    from cadence_bullet.errors import CadenceError
    from cadence_bullet.experiment.cluster import import_ray, start_ray

    ray = import_ray()
    monkeypatch.setattr(ray, "is_initialized", lambda: False)

    def refuse(**kwargs):
        raise ConnectionError("Could not find any running Ray instance.\nmore detail")

    monkeypatch.setattr(ray, "init", refuse)
    with pytest.raises(CadenceError) as e:
        start_ray("10.0.0.1:6379")
    assert str(e.value) == ("could not start the Ray cluster at 10.0.0.1:6379 (Could not find any running Ray "
                            "instance.); run the study in this process with --no-ray")


@pytest.mark.slow
def test_study_without_ray_runs_its_trials_in_this_process(tmp_path, monkeypatch, tiny_cfg):
    from cadence_bullet.experiment.run import run_experiment

    monkeypatch.chdir(tmp_path)
    cfg = apply_overrides(tiny_cfg, {"dqn": {"total_timesteps": 100}, "dqfd": {"dqfd_pretrain_steps": 5},
                                     "experiment": {"policies": ["ground_truth"]}})
    record = run_experiment(cfg, "study", use_ray=False, log=lambda m: None)
    assert record["ray"] is None and record["models"] == {} and len(record["trials"]) == 1
    assert Path("study/policies/ground-truth-s0/test.json").is_file()
    assert Path("study/report/index.html").read_text().count("data:image/png;base64,") >= 3
    assert "| claim of the paper |" in Path("study/report/claims.md").read_text()


@pytest.mark.slow
def test_smoke_runs_every_stage_on_a_sliver_and_prices_the_whole_study(tmp_path, monkeypatch):
    from cadence_bullet.data.cache import plan_chunks
    from cadence_bullet.experiment.smoke import SMOKE_WORLD_M, run_smoke, smoke_preset
    from cadence_bullet.world.spec import load_grids

    monkeypatch.chdir(tmp_path)
    cfg = get_preset("tiny")
    record = run_smoke(cfg, "smoke", use_ray=False, log=lambda m: None)
    out = Path("smoke")
    cost, rates = record["cost"], json.loads((out / "rates.json").read_text())
    # the sliver flew the preset's shapes in its own small world
    assert smoke_preset(cfg).name == "tiny-smoke" and len(record["trials"]) == 2
    for t in record["trials"]:
        run_cfg = json.loads((Path(t["run"]) / "config.json").read_text())["preset"]
        assert run_cfg["camera"] == json.loads(json.dumps(cfg.to_dict()["camera"]))
        assert run_cfg["world"]["size_m"] == SMOKE_WORLD_M and run_cfg["world"]["grid_res_m"] == cfg.world.grid_res_m
    # the rates were measured on the preset's own world, kept for a real run
    occupied = load_grids(Path("worlds/tiny-7"))[2]["occupied"]
    assert rates["world"]["n_views"] == 4 * int((~occupied).sum()) == sum(len(c) for c in plan_chunks(occupied, 8)[0])
    # every figure is a measured rate times the full study's count
    plan = plan_experiment(cfg)
    assert cost["counts"]["trials"] == len(plan.policies) * len(plan.seeds)
    assert cost["counts"]["depth_networks"] == [m.name for m in plan.models]
    assert cost["hours"]["caches"] == pytest.approx(  # rounded to 0.01 h in cost.json
        rates["world"]["n_views"] * rates["cache"]["s_per_view"] / 3600, abs=0.006)
    views = rates["world"]["n_views"]
    assert cost["disk_gb"]["caches"] == pytest.approx(views * rates["cache"]["bytes_per_view"] / 1e9, abs=0.06)
    # uncompressed rgb (3 bytes) and uint16 depth (2) per pixel, a little header and metadata
    assert 5 * cfg.camera.width_px * cfg.camera.height_px <= rates["cache"]["bytes_per_view"] \
        < 6 * cfg.camera.width_px * cfg.camera.height_px
    assert rates["nav"]["transition_bytes"] > 0 and all(
        v["train_s_per_image"] > 0 for v in rates["networks"].values())
    page = (out / "cost.md").read_text()
    assert "On this machine" in page and "Disk" in page
    # a second call measures, trains and tests nothing again
    stamps = {t["run"]: (Path(t["run"]) / "test.json").stat().st_mtime_ns for t in record["trials"]}
    again = run_smoke(cfg, "smoke", use_ray=False, log=lambda m: None)
    assert json.loads((out / "rates.json").read_text()) == rates
    assert {t["run"]: (Path(t["run"]) / "test.json").stat().st_mtime_ns for t in again["trials"]} == stamps
