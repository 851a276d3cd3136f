"""Training on the tiny data set: the pieces work together, resume after a kill, evaluation."""

import dataclasses
import json

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

from cadence_bullet.cli import main
from cadence_bullet.config import apply_overrides, get_preset
from cadence_bullet.data.collect import collect_rgbd
from cadence_bullet.errors import ConfigError, DatasetError
from cadence_bullet.perception.metrics import DepthMetrics
from cadence_bullet.perception.model_folder import load_model, model_spec
from cadence_bullet.perception.network import SlimmableDepthNet, priced_size
from cadence_bullet.perception.train import make_optimizer, train_mde, train_step
from cadence_bullet.world.build import generate_world


@pytest.fixture(scope="module")
def tiny_ds(tiny_pipeline):
    """The shared tiny pipeline's data set (48 samples of tiny-7, shards of 16), read-only."""
    return tiny_pipeline["ds"]


def test_metrics_definitions():
    gt = torch.tensor([1.0, 2.0, 4.0, 8.0]).view(1, 1, 2, 2)
    m = DepthMetrics()
    m.update(gt, gt)
    r = m.compute()
    assert r["r2"] == 1.0 and r["abs_rel"] == 0 and r["delta1"] == 1.0
    m = DepthMetrics()
    m.update(gt * 1.3, gt)
    r = m.compute()
    assert r["abs_rel"] == pytest.approx(0.3) and r["delta1"] == 0 and r["delta2"] == 1.0
    assert r["rmse_log"] == pytest.approx(np.log(1.3))
    ss_res = float(((gt * 0.3) ** 2).sum())
    ss_tot = float(((gt - gt.mean()) ** 2).sum())
    assert r["r2"] == pytest.approx(1 - ss_res / ss_tot)


def test_near_range_metrics_count_only_near_pixels():
    gt = torch.tensor([2.0, 10.0, 40.0, 255.0]).view(1, 1, 2, 2)
    pred = torch.tensor([2.2, 10.0, 80.0, 100.0]).view(1, 1, 2, 2)
    m = DepthMetrics(near_m=32.0)
    m.update(pred, gt)
    r = m.compute()
    assert r["near_pixels"] == 2 and r["pixels"] == 4
    assert r["near_abs_rel"] == pytest.approx(0.05)  # (0.1 + 0) / 2: the far pixels' errors stay out
    assert r["near_rmse"] == pytest.approx((0.04 / 2) ** 0.5)
    assert r["near_delta1"] == 1.0 and r["delta1"] == 0.5
    assert np.isnan(DepthMetrics(near_m=1.5).compute()["near_abs_rel"])  # no near pixel: NaN, not 0


def test_depth_losses():
    from cadence_bullet.perception.train import depth_loss

    t = torch.tensor([1.0, 4.0, 100.0]).view(1, 1, 1, 3)
    p = t * 2
    assert float(depth_loss(p, t, "l1", 255.0)) == pytest.approx(105 / 3 / 255)
    assert float(depth_loss(p, t, "log_l1", 255.0)) == pytest.approx(np.log(2))  # relative: each pixel the same
    inv = float(depth_loss(p, t, "inv_l1", 255.0))
    assert inv == pytest.approx(0.5 * (0.5 + 0.125 + 0.005) / 3)  # the nearest pixel weighs most
    assert float(depth_loss(p, t, "rel_l1", 255.0)) == pytest.approx(1.0)  # AbsRel: each pixel 100 % too far
    # too far costs more than too near by the same factor: 2x too far is 1.0, 2x too near 0.5
    assert float(depth_loss(t / 2, t, "rel_l1", 255.0)) == pytest.approx(0.5)
    # below the 0.5 m floor neither log nor inverse blows up
    assert np.isfinite(float(depth_loss(torch.zeros(1, 1, 1, 3), t, "log_l1", 255.0)))
    with pytest.raises(ValueError, match="unknown depth loss"):
        depth_loss(p, t, "l2", 255.0)
    with pytest.raises(ConfigError, match="mde.loss"):
        apply_overrides(get_preset("tiny"), {"mde": {"loss": "l2"}})


def test_gradient_matching_sees_edges_not_scale():
    from cadence_bullet.perception.train import gradient_loss

    target = torch.full((2, 1, 16, 16), 40.0)
    target[..., :, :8] = 5.0  # a wall at 5 m in front of the street at 40 m
    assert float(gradient_loss(3.0 * target, target)) == pytest.approx(0.0, abs=1e-6)  # a constant factor
    shifted = torch.roll(target, 2, dims=-1)  # the edge two pixels off
    blurred = torch.nn.functional.avg_pool2d(target, 5, 1, 2, count_include_pad=False)
    assert float(gradient_loss(shifted, target)) > 0.1
    assert 0 < float(gradient_loss(blurred, target)) < float(gradient_loss(shifted, target))
    with pytest.raises(ConfigError, match="mde.grad_weight"):
        apply_overrides(get_preset("tiny"), {"mde": {"grad_weight": -1.0}})


def test_the_best_epoch_is_chosen_on_the_metric_the_loss_weighs():
    from cadence_bullet.perception.train import _selection_metric

    assert _selection_metric("l1") == "rmse"  # the paper's loss: metres
    assert _selection_metric("log_l1") == _selection_metric("inv_l1") == _selection_metric("rel_l1") == "abs_rel"


def test_sandwich_steps_train_the_largest_the_smallest_and_one_other():
    from cadence_bullet.perception.train import step_widths

    rhos = (0.25, 1.0, 0.125, 0.5)
    gen = torch.Generator().manual_seed(0)
    assert step_widths(rhos, "all", gen) == (1.0, 0.5, 0.25, 0.125)
    drawn = [step_widths(rhos, "sandwich", gen) for _ in range(200)]
    assert all(w[0] == 1.0 and w[2] == 0.125 and w[1] in (0.5, 0.25) for w in drawn)
    middle = [w[1] for w in drawn]
    assert 60 < middle.count(0.5) < 140  # each middle width about half the steps (binomial sd 7)
    again = torch.Generator().manual_seed(0)
    assert [step_widths(rhos, "sandwich", again) for _ in range(200)] == drawn  # seeded
    assert step_widths((1.0, 1 / 32, 1 / 64), "sandwich", gen) == (1.0, 1 / 32, 1 / 64)  # three: all of them
    with pytest.raises(ConfigError, match="mde.width_sampling"):
        apply_overrides(get_preset("tiny"), {"mde": {"width_sampling": "random"}})


@pytest.mark.parametrize("on", [False, True])
def test_augmentation_runs_only_where_switched_on(tiny_ds, tmp_path, monkeypatch, on):
    import cadence_bullet.perception.train as train

    calls = []
    real = train.augment
    monkeypatch.setattr(train, "augment", lambda *a: calls.append(1) or real(*a))
    cfg = dataclasses.replace(get_preset("tiny").mde, epochs=1, max_train_images=8, bn_calibration_images=0,
                              augment=on)
    train_mde(tiny_ds, tmp_path / "m", cfg, seed=0, progress=False, log=lambda *a: None)
    assert len(calls) == (1 if on else 0)  # 8 images, batch 8: one step


def test_the_first_full_width_epochs_train_the_widest_width_alone(tiny_ds, tmp_path, monkeypatch):
    import cadence_bullet.perception.train as train

    trained = []
    real = train.train_step
    monkeypatch.setattr(train, "train_step", lambda net, opt, rgb, depth, distill, loss, rhos, gw, **kw:
                        trained.append(tuple(rhos)) or real(net, opt, rgb, depth, distill, loss, rhos, gw, **kw))
    cfg = dataclasses.replace(get_preset("tiny").mde, epochs=3, full_width_share=0.7, max_train_images=8,
                              bn_calibration_images=0, val_images=2)
    train_mde(tiny_ds, tmp_path / "m", cfg, seed=0, progress=False, log=lambda *a: None)
    widths = tuple(sorted(cfg.rhos, reverse=True))
    assert trained == [widths[:1], widths[:1], widths]  # 0.7 x 3 epochs: 2; 8 images, batch 8: one step an epoch
    assert [dataclasses.replace(cfg, epochs=e).full_width_epochs() for e in (1, 2, 10, 14)] == [0, 1, 7, 9]
    with pytest.raises(ConfigError, match="mde.full_width_share"):
        apply_overrides(cfg, {"full_width_share": 1.0})


def test_training_on_several_worlds_joins_their_splits(tiny_ds, tmp_path, monkeypatch):
    import cadence_bullet.perception.train as train
    from cadence_bullet.data.dataset import RGBDDataset

    tiny = get_preset("tiny")
    generate_world(tiny.world, 8, "tiny", tmp_path / "tiny-8")
    other = tmp_path / "tiny-8-ds"
    collect_rgbd(tmp_path / "tiny-8", other, apply_overrides(tiny, {"collect": {"n_samples": 24, "shard_size": 8}}),
                 seed=8, progress=False)
    n = {d: {s: len(RGBDDataset(d, s)) for s in ("train", "val")} for d in (tiny_ds, other)}
    seen = []
    real = train.train_step
    monkeypatch.setattr(train, "train_step",
                        lambda net, opt, rgb, *a, **kw: seen.append(rgb.clone()) or real(net, opt, rgb, *a, **kw))
    cfg = dataclasses.replace(tiny.mde, epochs=1, max_train_images=0, bn_calibration_images=0, batch_size=64)
    assert main(["mde", "train", "--preset", "tiny", "--dataset", str(tiny_ds), str(other), "--out",
                 str(tmp_path / "m"), "--epochs", "1", "--quiet"]) == 0
    c = json.loads((tmp_path / "m" / "config.json").read_text())["dataset"]
    assert c["dirs"] == [str(tiny_ds.resolve()), str(other.resolve())] and c["dir"] == str(tiny_ds.resolve())
    assert c["n_train"] == n[tiny_ds]["train"] + n[other]["train"] and c["n_val"] == n[tiny_ds]["val"] + n[other]["val"]
    # every training image of both worlds was trained on, each once an epoch
    seen.clear()
    train_mde([tiny_ds, other], tmp_path / "once", cfg, seed=0, progress=False, log=lambda *a: None)
    got = sorted(bytes(x.numpy()) for batch in seen for x in batch)
    want = sorted(bytes(RGBDDataset(d, "train")[i]["rgb"].numpy()) for d in (tiny_ds, other)
                  for i in range(n[d]["train"]))
    assert got == want
    # a data set of another camera is refused with its name
    wide = tmp_path / "wide"
    collect_rgbd(tmp_path / "tiny-8", wide, apply_overrides(tiny, {"collect": {"n_samples": 8, "shard_size": 8},
                                                                   "camera": {"width_px": 72}}),
                 seed=8, progress=False)
    with pytest.raises(DatasetError, match=f"{wide}: its camera"):
        train_mde([tiny_ds, wide], tmp_path / "refused", cfg, seed=0, progress=False, log=lambda *a: None)
    assert main(["mde", "train", "--preset", "tiny", "--dataset", str(tiny_ds), str(wide), "--out",
                 str(tmp_path / "refused"), "--quiet"]) != 0


def test_training_layout_follows_the_switch_and_the_cpu():
    from cadence_bullet.perception.train import memory_format

    assert memory_format("channels_last") is torch.channels_last
    assert memory_format("contiguous") is torch.contiguous_format
    wide = torch.backends.cpu.get_cpu_capability().startswith("AVX512")
    assert memory_format("auto") is (torch.channels_last if wide else torch.contiguous_format)
    with pytest.raises(ConfigError, match="mde.memory_format"):
        apply_overrides(get_preset("tiny"), {"mde": {"memory_format": "nhwc"}})


@pytest.mark.numerics
@pytest.mark.parametrize("loss", ["l1", "log_l1", "inv_l1", "rel_l1"])
def test_every_loss_and_distillation_lower_every_widths_loss(loss):
    torch.manual_seed(0)
    net = SlimmableDepthNet(16, (1.0, 0.5))
    opt = torch.optim.AdamW(net.parameters(), 5e-3)
    x = torch.randint(0, 255, (4, 3, 32, 32), dtype=torch.uint8)
    y = x.float().mean(1, keepdim=True) + 1
    first = train_step(net, opt, x, y, distill=True, loss=loss)
    for _ in range(30):
        last = train_step(net, opt, x, y, distill=True, loss=loss)
    assert all(last[r] < first[r] for r in (1.0, 0.5))


@pytest.mark.numerics
def test_a_step_lowers_every_widths_loss():
    torch.manual_seed(0)
    net = SlimmableDepthNet(16, (1.0, 0.5))
    opt = torch.optim.AdamW(net.parameters(), 5e-3)
    x = torch.randint(0, 255, (4, 3, 32, 32), dtype=torch.uint8)
    y = x.float().mean(1, keepdim=True) + 1  # a learnable target
    first = train_step(net, opt, x, y)
    for _ in range(30):
        last = train_step(net, opt, x, y)
    assert all(last[r] < first[r] for r in (1.0, 0.5))


@pytest.mark.numerics
def test_the_shared_stem_gives_every_width_the_same_prediction_and_the_same_gradients():
    # the quick shape (floors, image skip, residual blocks, signed head) at a small image: a step with the
    # image-level convolutions run once for all widths must be the step with each width running its own
    cfg = get_preset("quick").mde
    torch.manual_seed(0)
    net = SlimmableDepthNet.from_config(cfg)
    x = torch.randint(0, 255, (3, 3, 36, 64), dtype=torch.uint8, generator=torch.Generator().manual_seed(1))
    y = 1 + 60 * torch.rand(3, 1, 36, 64, generator=torch.Generator().manual_seed(2))
    net.set_width(0.25)
    stem = net.shared_stem(x)
    assert net.rho == 0.25  # the stem is the widest width's; the network's width is left alone
    assert stem.enc0.shape[1] == 8 and stem.image_skip.shape[1] == 8  # alpha / 8 channels at rho 1
    for rho in cfg.rhos:  # float32 sums in another order: 1e-5 of the depth range
        net.set_width(rho)
        torch.testing.assert_close(net(x, stem), net(x), rtol=0, atol=1e-5 * cfg.max_depth_m)

    class NoStep:  # the gradients a step would apply, left in .grad
        def zero_grad(self, set_to_none=True):
            net.zero_grad(set_to_none=set_to_none)

        def step(self):
            pass

    grads, losses = [], []
    for share in (False, True):
        losses.append(train_step(net, NoStep(), x, y, False, cfg.loss, None, cfg.grad_weight, share_stem=share))
        grads.append({n: p.grad.clone() for n, p in net.named_parameters() if p.grad is not None})
    assert losses[0].keys() == losses[1].keys() == set(cfg.rhos)
    for rho in cfg.rhos:
        assert losses[1][rho] == pytest.approx(losses[0][rho], rel=1e-5)
    assert grads[0].keys() == grads[1].keys()
    # the whole gradient to float32 rounding (a conv bias before a batch norm has zero gradient in exact
    # arithmetic and rounding noise in either way: compared within the whole vector, not alone)
    flat = [torch.cat([g[n].flatten() for n in sorted(g)]) for g in grads]
    assert float((flat[1] - flat[0]).norm() / flat[0].norm()) < 1e-4
    for name in ("enc.0.conv.weight", "image_conv.conv.weight"):  # the two convolutions the stem shares
        scale = float(grads[0][name].abs().max())
        torch.testing.assert_close(grads[1][name], grads[0][name], rtol=1e-4, atol=1e-4 * scale)


@pytest.mark.numerics
def test_the_full_width_loss_weight_scales_only_the_widest_widths_gradient(tiny_ds, tmp_path, monkeypatch):
    import cadence_bullet.perception.train as train

    torch.manual_seed(0)
    net = SlimmableDepthNet(16, (1.0, 0.5))
    x = torch.randint(0, 255, (2, 3, 32, 32), dtype=torch.uint8, generator=torch.Generator().manual_seed(1))
    y = x.float().mean(1, keepdim=True) + 1

    class NoStep:  # leaves the step's gradients in .grad
        def zero_grad(self, set_to_none=True):
            net.zero_grad(set_to_none=set_to_none)

        def step(self):
            pass

    def grads(widths, weight):
        losses = train_step(net, NoStep(), x, y, False, "log_l1", widths, 0.5, full_width_weight=weight)
        return losses, torch.cat([(p.grad if p.grad is not None else torch.zeros_like(p)).flatten()
                                  for p in net.parameters()])

    (l1, g1), (l3, g3), (_, wide) = grads((1.0, 0.5), 1.0), grads((1.0, 0.5), 3.0), grads((1.0,), 1.0)
    assert l3 == l1  # the losses reported are unweighted
    # weight 3 adds twice the widest width's own gradient (float32 sums in another order)
    torch.testing.assert_close(g3 - g1, 2 * wide, rtol=0, atol=1e-4 * float(g1.abs().max()))
    # train_mde passes the config's weight to every step
    seen = []
    real = train.train_step
    monkeypatch.setattr(train, "train_step", lambda *a, **kw: seen.append(kw["full_width_weight"]) or real(*a, **kw))
    cfg = dataclasses.replace(get_preset("tiny").mde, epochs=1, max_train_images=8, bn_calibration_images=0,
                              val_images=2, full_width_loss_weight=2.0)
    train_mde(tiny_ds, tmp_path / "m", cfg, seed=0, progress=False, log=lambda *a: None)
    assert seen == [2.0]
    with pytest.raises(ConfigError, match="mde.full_width_loss_weight"):
        apply_overrides(cfg, {"full_width_loss_weight": 0})


@pytest.mark.numerics
def test_the_training_optimizer_keeps_the_narrow_widths_inference_weights_fresh():
    # a slimmed layer keeps a contiguous copy of its weight slice for inference, keyed on the weights'
    # version counters: the optimizer must bump them (torch's fused AdamW does not), or every validation
    # after the first runs the narrow widths with the first one's weights
    cfg = get_preset("tiny").mde
    torch.manual_seed(0)
    net = SlimmableDepthNet.from_config(cfg)
    opt = make_optimizer(net, cfg)
    x = torch.randint(0, 256, (4, 3, 36, 64), dtype=torch.uint8)
    y = x.float().mean(1, keepdim=True) / 4 + 1
    narrow = min(net.rhos)
    net.eval().set_width(narrow)
    with torch.no_grad():
        before = net(x)  # fills the inference caches
    train_step(net, opt, x, y, loss=cfg.loss)
    fresh = SlimmableDepthNet.from_config(cfg)
    fresh.load_state_dict(net.state_dict())
    with torch.no_grad():
        net.eval().set_width(narrow)
        fresh.eval().set_width(narrow)
        after, want = net(x), fresh(x)
    assert not torch.equal(after, before)
    torch.testing.assert_close(after, want, rtol=0, atol=0)  # the same weights, the same ops


def test_train_resume_and_eval(tiny_ds, tmp_path, capsys):
    cfg = get_preset("tiny").mde  # alpha 16, 2 epochs
    full = train_mde(tiny_ds, tmp_path / "full", cfg, seed=0, progress=False, log=lambda *a: None)
    assert full["epochs"] == 2 and (tmp_path / "full" / "best.safetensors").is_file()

    class Killed(Exception):
        pass

    def die_after_epoch_1(msg):
        if msg.startswith("epoch 1:"):
            raise Killed

    with pytest.raises(Killed):
        train_mde(tiny_ds, tmp_path / "resumed", cfg, seed=0, progress=False, log=die_after_epoch_1)
    assert json.loads((tmp_path / "resumed" / "history.json").read_text())[-1]["epoch"] == 1
    resumed = train_mde(tiny_ds, tmp_path / "resumed", cfg, seed=0, progress=False, log=lambda *a: None)
    assert resumed["epochs"] == 2
    a = load_file(tmp_path / "full" / "best.safetensors")
    b = load_file(tmp_path / "resumed" / "best.safetensors")
    assert all(torch.allclose(a[k].float(), b[k].float(), atol=1e-5) for k in a)

    # a finished model copied without its resume state (as models/quick-7 is committed) is not trained again
    import shutil

    shutil.copytree(tmp_path / "full", tmp_path / "copied", ignore=shutil.ignore_patterns("last.pt", "tb"))
    weights = (tmp_path / "copied" / "best.safetensors").read_bytes()
    again = train_mde(tiny_ds, tmp_path / "copied", cfg, seed=0, progress=False, log=lambda *a: None)
    assert again == json.loads(json.dumps(full)) and (tmp_path / "copied" / "best.safetensors").read_bytes() == weights
    assert not (tmp_path / "copied" / "last.pt").exists()

    net = load_model(tmp_path / "full")
    assert net.alpha == 16 and net.rhos == (1.0, 0.5, 0.25, 0.125)
    assert main(["mde", "eval", "--model", str(tmp_path / "full")]) == 0
    metrics = json.loads((tmp_path / "full" / "metrics.json").read_text())
    assert set(metrics["test"]) == {"1", "0.5", "0.25", "0.125"} and "holdout_quadrant" in metrics
    from cadence_bullet.data.dataset import RGBDDataset
    from cadence_bullet.perception.train import evaluate

    test_split = RGBDDataset(tiny_ds, "test")
    assert metrics["n_test"] == len(test_split)
    for rho, scores in evaluate(net, test_split).items():  # the file holds what the model scores, width by width
        assert metrics["test"][rho] == pytest.approx(scores, rel=1e-6), rho  # same kernels, one process: ~exact
    out = capsys.readouterr().out
    assert "R2" in out and "< 32 m: AbsRel" in out
    assert all(0 <= v["near_abs_rel"] and 0 <= v["near_delta1"] <= 1 for v in metrics["test"].values())
    # another data set (an unseen world's) is written beside, the model's own metrics stay
    tiny = get_preset("tiny")
    generate_world(tiny.world, 8, "tiny", tmp_path / "tiny-8")
    other = tmp_path / "other-world"
    collect_rgbd(tmp_path / "tiny-8", other, apply_overrides(tiny, {"collect": {"n_samples": 16, "shard_size": 16}}),
                 seed=8, progress=False)
    before = (tmp_path / "full" / "metrics.json").read_bytes()
    assert main(["mde", "eval", "--model", str(tmp_path / "full"), "--dataset", str(other)]) == 0
    assert (tmp_path / "full" / "metrics.json").read_bytes() == before
    assert json.loads((tmp_path / "full" / "metrics-other-world.json").read_text())["dataset"] == str(other)
    with pytest.raises(DatasetError, match="other settings"):
        train_mde(tiny_ds, tmp_path / "full", apply_overrides(cfg, {"alpha": 24}), progress=False)


def test_validation_runs_on_a_draw_of_val_images(tiny_ds, tmp_path):
    from cadence_bullet.data.dataset import RGBDDataset

    n_val, pixels = len(RGBDDataset(tiny_ds, "val")), 36 * 64  # tiny's camera
    cfg = apply_overrides(get_preset("tiny").mde, {"epochs": 2, "val_images": 2})
    assert n_val > 2
    train_mde(tiny_ds, tmp_path / "two", cfg, seed=0, progress=False, log=lambda *a: None)
    train_mde(tiny_ds, tmp_path / "all", apply_overrides(cfg, {"val_images": 0}), seed=0, progress=False,
              log=lambda *a: None)
    seen = [[h["val"]["1"]["pixels"] for h in json.loads((tmp_path / d / "history.json").read_text())]
            for d in ("two", "all")]
    assert all(0 < n <= 2 * pixels < m for n, m in zip(*seen, strict=True))  # two images, not the whole split
    with pytest.raises(ConfigError, match="image counts"):
        apply_overrides(cfg, {"val_images": -1})


def test_a_model_folder_from_before_the_floor_and_the_switches_reads_as_the_paper(tiny_ds, tmp_path):
    cfg = apply_overrides(get_preset("tiny").mde, {"epochs": 1, "min_channels": 1, "activation": "selu",
                                                   "image_skip": False, "encoder_residuals": 0, "signed_head": False,
                                                   "deep_min_channels": 0, "val_images": 0})
    first = train_mde(tiny_ds, tmp_path / "m", cfg, seed=0, progress=False, log=lambda *a: None)
    path = tmp_path / "m" / "config.json"
    old = json.loads(path.read_text())
    for part in ("network", "train"):  # as written before the floor, the activation, the skip, the residuals, the head
        for key in ("min_channels", "activation", "image_skip", "encoder_residuals", "signed_head",
                    "deep_min_channels"):
            del old[part][key]
    del old["train"]["val_images"], old["train"]["full_width_share"], old["train"]["full_width_loss_weight"]
    path.write_text(json.dumps(old))
    spec, net = model_spec(tmp_path / "m"), load_model(tmp_path / "m")
    assert (spec.min_channels, spec.activation, spec.image_skip, spec.encoder_residuals, spec.signed_head,
            spec.deep_min_channels) == (1, "selu", False, 0, False, 0)
    assert net.image_conv is None and not any(len(stage) for stage in net.res) and net.out_negative is None
    assert isinstance(net.act, torch.nn.SELU)
    assert train_mde(tiny_ds, tmp_path / "m", cfg, seed=0, progress=False, log=lambda *a: None) == first
    for other in ({"min_channels": 2}, {"activation": "relu"}, {"image_skip": True}, {"encoder_residuals": 1},
                  {"signed_head": True}, {"deep_min_channels": 8}):
        with pytest.raises(DatasetError, match="other settings"):
            train_mde(tiny_ds, tmp_path / "m", apply_overrides(cfg, other), progress=False)


@pytest.mark.numerics
def test_predictions_in_the_cache_equal_running_the_model(tiny_ds, tiny_world, tmp_path):
    from cadence_bullet.data.cache import Cache, build_cache
    from cadence_bullet.perception.network import predict_depth
    from cadence_bullet.perception.predict import predict_into_cache

    cfg = get_preset("tiny")
    train_mde(tiny_ds, tmp_path / "m", apply_overrides(cfg.mde, {"epochs": 1}), progress=False, log=lambda *a: None)
    build_cache(tiny_world, tmp_path / "c", cfg, progress=False)
    info = predict_into_cache(tmp_path / "c", tmp_path / "m", progress=False)
    sha = info["model_sha256_16"]
    assert info["chunks_predicted_now"] > 0
    assert info["arrays"] == [f"pred-{sha}-rho{r}" for r in ("1", "0.5", "0.25", "0.125")]
    cache = Cache(tmp_path / "c")
    net = load_model(tmp_path / "m")
    ix, iy = np.argwhere(cache.chunk[..., 0] >= 0)[3]
    for rho, name in zip(net.rhos, info["arrays"], strict=True):
        k, r = cache.locate(int(ix), int(iy), 2)
        cached = cache.array(name)[k][r]
        direct = predict_depth(net, np.asarray(cache.observe(int(ix), int(iy), 2).rgb), rho)
        # the cache predicts in batches, this is one image: float sums in another order may round to
        # the neighbouring centimetre, never further (1 cm: the codec's step)
        diff = np.abs(cached.astype(np.int32) - np.round(direct * 100).astype(np.int32))
        assert diff.max() <= 1 and (diff == 0).mean() > 0.99
    again = predict_into_cache(tmp_path / "c", tmp_path / "m", progress=False)
    assert again["chunks_predicted_now"] == 0  # resumable: finished chunks are skipped
    # the cache's own chunks are untouched: a rebuild renders nothing
    assert build_cache(tiny_world, tmp_path / "c", cfg, progress=False)["rendered"] == 0
    assert Cache(tmp_path / "c").manifest["latest_predictions"] == sha  # and stay registered


@pytest.mark.slow
def test_experiments_write_every_figure(tiny_ds, tmp_path):
    from cadence_bullet.perception.experiments import run_experiments

    base = apply_overrides(get_preset("tiny").mde, {"alpha": 16})
    res = run_experiments(tiny_ds, tmp_path / "x", base, statics=(8, 16), epochs=1, max_train_images=16, n_test=8,
                          log=lambda *a: None)
    assert set(res) == {"static-8", "static-16", "slim-I", "slim-II"}
    assert set(res["slim-II"]["test"]) == {"1", "0.03125", "0.015625"}
    for f in ("r2_curves.png", "depth_examples.png", "r2_table.md", "finding.md", "results.json"):
        assert (tmp_path / "x" / f).stat().st_size > 100, f
    assert "configuration I" in (tmp_path / "x" / "finding.md").read_text()
    # configuration I keeps the preset's channel floors, image skip and residual blocks, priced as
    # DGNLNet's static size of equal work; configuration II the paper's rule, head and encoder (its point
    # is sizes 2 and 1), priced at alpha x rho; ``auto`` gives every network here SELU (at alpha 16 the
    # full-resolution layers have 2 channels)
    assert base.min_channels > 1 and base.activation == "auto" and base.image_skip
    assert {model_spec(tmp_path / "x" / n).activation for n in res} == {"selu"}
    assert [model_spec(tmp_path / "x" / n).image_skip for n in ("slim-I", "slim-II")] == [True, False]
    assert [model_spec(tmp_path / "x" / n).encoder_residuals for n in ("slim-I", "slim-II")] == \
        [base.encoder_residuals, 0] and base.encoder_residuals > 0
    assert [model_spec(tmp_path / "x" / n).signed_head for n in ("slim-I", "slim-II")] == [True, False]
    assert [model_spec(tmp_path / "x" / n).deep_min_channels for n in ("slim-I", "slim-II")] == \
        [base.deep_min_channels, 0] and base.deep_min_channels > base.min_channels
    slim_i, slim_ii = res["slim-I"]["priced_size"], res["slim-II"]["priced_size"]
    shape_i = dict(image_skip=True, encoder_residuals=base.encoder_residuals, signed_head=True,
                   deep_min_channels=base.deep_min_channels)
    assert slim_i["1"] == priced_size(16, 1.0, base.min_channels, 36, 64, **shape_i) > 16
    assert slim_i["0.125"] == priced_size(16, 0.125, base.min_channels, 36, 64, **shape_i) > \
        priced_size(16, 0.125, base.min_channels, 36, 64) > 2
    assert slim_ii == {"1": 16, "0.03125": 0.5, "0.015625": 0.25}
    assert f"| slim-I (rho 0.125) | {slim_i['0.125']:.3g} |" in (tmp_path / "x" / "r2_table.md").read_text()
