import math

import numpy as np
import pytest
import torch

from cadence_bullet.perception.network import SlimmableDepthNet, macs, predict_depth, priced_size
from cadence_bullet.perception.slim import READOUT_MAX_INPUTS, SlimConv2d, SwitchableBatchNorm2d, active, set_width

RHOS = (1.0, 0.5, 0.25, 0.125)
pytestmark = pytest.mark.numerics  # exact equalities between slimmed and standalone networks


def _rgb(n=2, h=36, w=64, seed=0):
    return torch.from_numpy(np.random.default_rng(seed).integers(0, 256, (n, 3, h, w), dtype=np.uint8))


@pytest.mark.parametrize("rho", RHOS)
def test_output_shape_and_range_at_every_width(rho):
    net = SlimmableDepthNet(64, RHOS, max_depth=255.0).eval()
    net.set_width(rho)
    out = net(_rgb(h=36, w=64))  # 36 is not a multiple of 16: padded and cropped
    assert out.shape == (2, 1, 36, 64) and out.dtype == torch.float32
    assert float(out.detach().min()) >= 0.0 and float(out.detach().max()) <= 255.0


@pytest.mark.parametrize("residuals", [0, 2])
def test_slimmed_net_equals_a_standalone_smaller_net_with_the_same_weights(residuals):
    torch.manual_seed(0)
    big = SlimmableDepthNet(64, (1.0, 0.5), encoder_residuals=residuals).eval()
    small = SlimmableDepthNet(32, (1.0,), encoder_residuals=residuals).eval()
    sd = small.state_dict()
    for name, w in big.state_dict().items():
        if name.endswith("num_batches_tracked"):
            continue
        if ".bns.0." in name:  # the big net's full-width norms are not used at rho = 0.5
            continue
        target = name.replace(".bns.1.", ".bns.0.")
        if target not in sd or name == target and ".bns." in name:
            continue
        t = sd[target]
        sd[target] = w[tuple(slice(0, s) for s in t.shape)].clone()
    small.load_state_dict(sd)
    big.set_width(0.5)
    x = _rgb()
    assert torch.allclose(big(x), small(x), atol=1e-5)


def test_switchable_batch_norm_keeps_separate_statistics():
    net = SlimmableDepthNet(32, (1.0, 0.5)).train()
    for rho in (1.0, 0.5):
        net.set_width(rho)
        net(_rgb(4, seed=int(rho * 10)))
    bn = net.enc_bn[0]
    assert bn.bns[0].running_mean.shape[0] == 4 and bn.bns[1].running_mean.shape[0] == 2
    assert bn.bns[0].num_batches_tracked == 1 and bn.bns[1].num_batches_tracked == 1
    assert not torch.allclose(bn.bns[0].running_mean[:2], bn.bns[1].running_mean)


def test_batch_norm_calibration_averages_each_widths_statistics():
    from cadence_bullet.perception.slim import calibrate_batch_norm

    net = SlimmableDepthNet(32, (1.0, 0.5)).train()
    x = _rgb(8, h=32, w=64, seed=3)  # multiples of 16: no padding between the input and the first norm
    for m in net.modules():  # statistics that lag far behind the weights
        if isinstance(m, torch.nn.BatchNorm2d):
            m.running_mean.fill_(5.0)
    weights = {k: v.clone() for k, v in net.state_dict().items() if "running" not in k and "batches" not in k}
    calibrate_batch_norm(net, [x[:4], x[4:]], (1.0, 0.5))
    assert not net.training and net.rho == 1.0
    assert all(torch.equal(v, net.state_dict()[k]) for k, v in weights.items())  # only statistics change
    for rho, k in ((1.0, 0), (0.5, 1)):
        net.set_width(rho)
        bn = net.enc_bn[0].bns[k]
        with torch.no_grad():
            feats = net.enc[0]((x.float() - net.mean) / net.std)  # what the first norm sees at this width
        # two half-batches of four: the average of their means is the mean over all eight images
        # (float sums in another order: 1e-4)
        assert torch.allclose(bn.running_mean, feats.mean(dim=(0, 2, 3)), atol=1e-4)
        assert bn.num_batches_tracked == 2


def test_unknown_width_is_a_clear_error():
    net = SlimmableDepthNet(32, (1.0, 0.5))
    with pytest.raises(ValueError, match=r"rho 0.3 is not one of the network's widths \[1.0, 0.5\]"):
        net.set_width(0.3)
    assert net.enc_bn[0].rho == 1.0  # nothing changed
    with pytest.raises(ValueError, match="multiple of 8"):
        SlimmableDepthNet(12)


def test_state_dict_round_trip_is_exact(tmp_path):
    from safetensors.torch import load_file, save_file

    a = SlimmableDepthNet(32, RHOS).eval()
    save_file(a.state_dict(), tmp_path / "w.safetensors")
    b = SlimmableDepthNet(32, RHOS).eval()
    b.load_state_dict(load_file(tmp_path / "w.safetensors"))
    x = _rgb()
    for rho in RHOS:
        a.set_width(rho)
        b.set_width(rho)
        assert torch.equal(a(x), b(x))


def test_rho_zero_skips_everything():
    net = SlimmableDepthNet(32, RHOS)
    d = predict_depth(net, None, 0.0, shape=(36, 64))
    assert d.shape == (36, 64) and not d.any()
    with pytest.raises(ValueError, match="needs an image"):
        predict_depth(net, None, 0.5)
    d = predict_depth(net, np.zeros((36, 64, 3), np.uint8), 0.5)
    assert d.shape == (36, 64) and d.min() > 0


def test_width_helpers():
    assert [active(64, r) for r in (1, 0.5, 1 / 64, 1 / 3)] == [64, 32, 1, 22]
    conv = SlimConv2d(8, 8, 3, padding=1)
    bn = SwitchableBatchNorm2d(8, (1.0, 0.5))
    set_width(torch.nn.Sequential(conv, bn), 0.5)
    assert conv(torch.zeros(1, 4, 5, 5)).shape == (1, 4, 5, 5)
    assert macs(64, 0.5, 72, 128) < macs(64, 1.0, 72, 128) / 3


def test_the_activation_is_a_switch_recorded_in_the_config():
    torch.manual_seed(0)
    relu = SlimmableDepthNet(32, RHOS, activation="relu").eval()
    selu = SlimmableDepthNet(32, RHOS).eval()
    selu.load_state_dict(relu.state_dict())  # same weights: only the activation differs
    x = torch.randint(0, 256, (2, 3, 36, 64), dtype=torch.uint8)
    assert isinstance(selu.act, torch.nn.SELU) and isinstance(relu.act, torch.nn.ReLU)  # DGNLNet's is the default
    assert not torch.allclose(relu(x), selu(x))
    assert relu.config()["activation"] == "relu"
    assert SlimmableDepthNet(**relu.config()).config() == relu.config()
    with pytest.raises(ValueError, match="activation"):
        SlimmableDepthNet(32, RHOS, activation="tanh")


def test_auto_activation_is_relu_only_where_no_hidden_layer_is_narrower_than_4_channels():
    from cadence_bullet.config import get_preset
    from cadence_bullet.perception.network import resolve_activation

    quick = get_preset("quick").mde
    assert SlimmableDepthNet.from_config(quick).activation == "relu"  # floor 4: every layer >= 4 channels
    assert resolve_activation("auto", 64, (1.0, 1 / 32, 1 / 64), 1) == "selu"  # configuration II: 1 channel
    assert [resolve_activation("auto", a, (1.0,)) for a in (8, 16, 32, 64)] == ["selu", "selu", "relu", "relu"]
    assert resolve_activation("auto", 64, RHOS, 1) == "selu"  # the paper's rule: rho 1/8 keeps one channel
    assert resolve_activation("selu", 64, (1.0,)) == "selu" and resolve_activation("relu", 8, (1.0,)) == "relu"
    with pytest.raises(ValueError, match="activation"):
        SlimmableDepthNet(32, RHOS, activation="auto")  # a network takes a resolved one


def test_channel_floor_keeps_every_hidden_layer_at_least_that_wide():
    assert [active(64, 1 / 8, 4), active(8, 1 / 8, 4), active(2, 1 / 8, 4), active(8, 1.0, 4)] == [8, 4, 2, 8]
    paper, floored = SlimmableDepthNet(64, RHOS), SlimmableDepthNet(64, RHOS, min_channels=4)
    k = RHOS.index(0.125)
    assert paper.head_bn.bns[k].num_features == 1 and floored.head_bn.bns[k].num_features == 4
    x = torch.zeros(2, 3, 36, 64, dtype=torch.uint8)
    floored.eval().set_width(0.125)
    assert floored(x).shape == (2, 1, 36, 64)
    assert floored.config()["min_channels"] == 4
    with pytest.raises(ValueError, match="min_channels"):
        SlimmableDepthNet(64, RHOS, min_channels=0)
    # the floor changes nothing at full width, and adds work only where ceil(rho * C) < floor
    assert macs(64, 1.0, 72, 128, 4) == macs(64, 1.0, 72, 128)
    assert macs(64, 0.5, 72, 128, 4) == macs(64, 0.5, 72, 128)
    assert macs(64, 0.125, 72, 128, 4) > 4 * macs(64, 0.125, 72, 128)


def test_the_deep_floor_widens_only_the_low_resolution_layers_and_is_priced_for_their_work():
    from cadence_bullet.perception.network import DEEP_LEVEL

    torch.manual_seed(0)
    plain = SlimmableDepthNet(64, RHOS, min_channels=4)
    deep = SlimmableDepthNet(64, RHOS, min_channels=4, deep_min_channels=8)
    k = RHOS.index(0.125)

    def kept(net):  # rho 1/8's channels of each encoder stage (level i + 1), the middle (4), the decoder (3 - i)
        enc = [bn.bns[k].num_features for bn in net.enc_bn]
        return enc, net.mid_bn[0].bns[k].num_features, [bn.bns[k].num_features for bn in net.dec_bn]

    # levels 1, 2, 3, 4 hold a/8, a/4, a/2, a = 8, 16, 32, 64 channels: ceil(rho * C) is 1, 2, 4, 8
    assert kept(plain) == ([4, 4, 4, 8], 8, [4, 4, 4, 4])
    floored = [max(c, 8) if level >= DEEP_LEVEL else c for level, c in zip((1, 2, 3, 4), [4, 4, 4, 8], strict=True)]
    assert kept(deep) == (floored, 8, [floored[2], floored[1], floored[0], 4])
    assert deep.head_bn.bns[k].num_features == 4  # full resolution keeps min_channels
    # the same convolutions, of which rho 1/8 uses wider slices; only its own norms grow
    grown = {n for n, t in deep.state_dict().items() if t.shape != plain.state_dict()[n].shape}
    assert sorted(deep.state_dict()) == sorted(plain.state_dict()) and grown
    assert all(".bns.2." in n or ".bns.3." in n for n in grown)  # rho 1/4's and 1/8's: rho 1 and 1/2 keep >= 8
    x = _rgb()
    for rho in RHOS:
        deep.eval().set_width(rho)
        assert deep(x).shape == (2, 1, 36, 64)
    plain.load_state_dict({n: t for n, t in deep.state_dict().items() if n not in grown}, strict=False)
    for rho in (1.0, 0.5):  # nothing changes where ceil(rho * C) >= 8 at every low-resolution layer
        deep.set_width(rho)
        plain.eval().set_width(rho)
        torch.testing.assert_close(deep(x), plain(x), rtol=0, atol=0)
    assert SlimmableDepthNet(**deep.config()).config() == deep.config() and deep.config()["deep_min_channels"] == 8
    with pytest.raises(ValueError, match="deep_min_channels"):
        SlimmableDepthNet(64, RHOS, deep_min_channels=-1)
    # its work: only where a low-resolution layer was below the deep floor (rho 1 and 1/2 are not)
    for rho in (1.0, 0.5):
        assert macs(64, rho, 72, 128, 4, deep_min_channels=8) == macs(64, rho, 72, 128, 4)
    assert macs(64, 0.125, 72, 128, 4, deep_min_channels=8) > macs(64, 0.125, 72, 128, 4)
    assert priced_size(64, 0.125, 4, deep_min_channels=8) > priced_size(64, 0.125, 4)
    assert priced_size(64, 0.125, 4, deep_min_channels=2) == priced_size(64, 0.125, 4)  # a lower one does nothing
    assert 8 < priced_size(64, 0.125, 1, deep_min_channels=8) < priced_size(64, 0.125, 4)  # the paper's rule up top


def test_priced_size_is_the_static_size_of_equal_work():
    assert [priced_size(64, r) for r in RHOS] == [64 * r for r in RHOS]  # the paper's rule: alpha * rho
    sizes = [priced_size(64, r, 4) for r in RHOS]
    assert sizes[:2] == [64.0, 32.0]  # no layer of rho 1 or 1/2 is below 4 channels
    assert 16 < sizes[3] < sizes[2] < 32  # floored rho 1/8 and 1/4 do work between static 16's and 32's
    # the priced size's static network does the floored width's work: log-linear between the two
    # neighbouring static sizes, so a 15 % margin covers the interpolation (MACs grow about as size^2)
    static_16, static_32 = macs(16, 1.0, 72, 128), macs(32, 1.0, 72, 128)
    t = math.log(sizes[3] / 16) / math.log(2)
    assert static_16 * (static_32 / static_16) ** t == pytest.approx(macs(64, 0.125, 72, 128, 4), rel=1e-9)
    assert priced_size(64, 0.0, 4) == 0.0


def test_the_image_skip_feeds_the_head_the_full_resolution_image_and_is_priced_for_its_work():
    torch.manual_seed(0)
    plain, skip = SlimmableDepthNet(32, RHOS, min_channels=4), SlimmableDepthNet(32, RHOS, min_channels=4,
                                                                                 image_skip=True)
    assert plain.image_conv is None and skip.image_conv.conv.weight.shape == (4, 3, 3, 3)  # 3 -> a/8, 3x3
    missing = skip.load_state_dict(plain.state_dict(), strict=False).missing_keys
    assert sorted(missing) == ["image_conv.conv.bias", "image_conv.conv.weight"]  # the only new weights
    x = torch.randint(0, 256, (2, 3, 36, 64), dtype=torch.uint8)
    for net in (plain, skip):
        net.eval().set_width(0.125)
    assert skip(x).shape == (2, 1, 36, 64) and not torch.allclose(skip(x), plain(x))
    with torch.no_grad():  # a zero skip is DGNLNet's head again
        skip.image_conv.conv.weight.zero_()
        skip.image_conv.conv.bias.zero_()
    torch.testing.assert_close(skip(x), plain(x), rtol=0, atol=0)
    assert skip.config()["image_skip"] and SlimmableDepthNet(**skip.config()).config() == skip.config()
    # its work: 3 x 9 multiply-accumulates per padded pixel and active head channel, priced as DGNLNet's
    # static network of equal work (above alpha at full width: 64 does less)
    for rho, channels in ((1.0, 8), (0.125, 4)):
        assert macs(64, rho, 72, 128, 4, image_skip=True) - macs(64, rho, 72, 128, 4) == 80 * 128 * 27 * channels
        assert priced_size(64, rho, 4, image_skip=True) > priced_size(64, rho, 4)
    assert 64 < priced_size(64, 1.0, 4, image_skip=True) < 128
    assert priced_size(64, 1.0, 1, image_skip=True) > 64  # priced for its work under the paper's rule too


def test_encoder_residual_blocks_deepen_the_low_resolution_stages_and_are_priced_for_their_work():
    torch.manual_seed(0)
    plain = SlimmableDepthNet(32, RHOS, min_channels=4)
    deep = SlimmableDepthNet(32, RHOS, min_channels=4, encoder_residuals=2)
    # two 3x3 blocks of the stage's width after the stages at 1/4, 1/8, 1/16 (8, 16, 32 channels), none at 1/2
    assert [[b.conv.weight.shape for b in stage] for stage in deep.res] == \
        [[], [(8, 8, 3, 3)] * 2, [(16, 16, 3, 3)] * 2, [(32, 32, 3, 3)] * 2]
    missing = deep.load_state_dict(plain.state_dict(), strict=False).missing_keys
    assert missing and all(k.startswith(("res.", "res_bn.")) for k in missing)  # the only new weights
    x = _rgb()
    for net in (plain, deep):
        net.eval().set_width(0.25)
    assert deep(x).shape == (2, 1, 36, 64) and not torch.allclose(deep(x), plain(x))
    with torch.no_grad():  # zero blocks (and fresh norms: mean 0, var 1, shift 0) add act(0) = 0: DGNLNet's encoder
        for stage in deep.res:
            for block in stage:
                block.conv.weight.zero_()
                block.conv.bias.zero_()
    torch.testing.assert_close(deep(x), plain(x), rtol=0, atol=0)
    assert SlimmableDepthNet(**deep.config()).config() == deep.config() and deep.config()["encoder_residuals"] == 2
    with pytest.raises(ValueError, match="encoder_residuals"):
        SlimmableDepthNet(32, RHOS, encoder_residuals=-1)
    # their work: blocks x 9 x channels^2 per pixel of each deepened stage (quick's padded 80 x 128)
    for rho, chans in ((1.0, (16, 32, 64)), (0.125, (4, 4, 8))):
        extra = sum(80 * 128 // 4**s * c * c * 9 for s, c in zip((2, 3, 4), chans, strict=True))
        assert macs(64, rho, 72, 128, 4, encoder_residuals=2) - macs(64, rho, 72, 128, 4) == 2 * extra
        assert priced_size(64, rho, 4, encoder_residuals=1) > priced_size(64, rho, 4)
    assert priced_size(64, 1.0, 1, encoder_residuals=1) > 64  # priced for its work under the paper's rule too


def test_a_signed_head_moves_a_narrow_width_both_ways_where_an_unsigned_one_is_stuck_at_its_bias():
    torch.manual_seed(0)
    plain = SlimmableDepthNet(32, RHOS, min_channels=4, activation="relu")
    signed = SlimmableDepthNet(32, RHOS, min_channels=4, activation="relu", signed_head=True)
    missing = signed.load_state_dict(plain.state_dict(), strict=False).missing_keys
    assert missing == ["out_negative.conv.weight", "out_negative.conv.bias"]  # the only new weights
    x = _rgb(h=72, w=128)
    seen = {}
    with torch.no_grad():  # the measured trap (docs/ablations.md): every head feature of rho 1/8 below zero
        for net in (plain, signed):
            net.eval().set_width(0.125)
            hook = net.head_bn.register_forward_hook(lambda m, i, o: seen.__setitem__("in", i[0]))
            net(x)
            hook.remove()
            # normalised with mean = each channel's maximum + 1 (variance 1, no affine shift): all below -1
            net.head_bn.bns[-1].running_mean.copy_(seen["in"].amax(dim=(0, 2, 3)) + 1.0)
    with torch.no_grad():
        stuck, free = plain(x), signed(x)
    assert float(stuck.max() - stuck.min()) == 0.0  # relu(x) = 0 everywhere: the depth is the bias alone
    assert float(free.max() - free.min()) > 1.0  # relu(-x) still carries the image (metres)
    with torch.no_grad():  # zero negative readout: the signed head is the unsigned one on relu(x)
        signed.out_negative.conv.weight.zero_()
        signed.out_negative.conv.bias.zero_()
        for net in (plain, signed):
            net.head_bn.bns[-1].running_mean.zero_()
    torch.testing.assert_close(signed(x), plain(x), rtol=0, atol=0)
    assert SlimmableDepthNet(**signed.config()).config() == signed.config() and signed.config()["signed_head"]
    # its work: one more multiply-accumulate per pixel and active head channel (quick's padded 80 x 128)
    for rho, channels in ((1.0, 8), (0.125, 4)):
        assert macs(64, rho, 72, 128, 4, signed_head=True) - macs(64, rho, 72, 128, 4) == 80 * 128 * channels
        assert priced_size(64, rho, 4, signed_head=True) > priced_size(64, rho, 4)
    assert priced_size(64, 1.0, 1, signed_head=True) > 64  # priced for its work under the paper's rule too


def test_the_signed_readout_is_two_convolutions_of_relu_x_and_relu_minus_x():
    torch.manual_seed(0)
    f = torch.nn.functional
    # alpha 64: 8 head channels at rho 1, 4 at the floored narrow widths (summed channel by channel);
    # alpha 128: 16 at rho 1, more than READOUT_MAX_INPUTS (its two convolutions)
    for alpha in (64, 128):
        net = SlimmableDepthNet(alpha, RHOS, min_channels=4, activation="relu", signed_head=True)
        x = torch.randn(2, alpha // 8, 9, 11)
        for rho in RHOS:
            net.set_width(rho)
            i = active(alpha // 8, rho, 4)
            assert net.out.is_readout() == (i <= READOUT_MAX_INPUTS)
            want = (f.conv2d(torch.relu(x[:, :i]), net.out.conv.weight[:, :i], net.out.conv.bias)
                    + f.conv2d(torch.relu(-x[:, :i]), net.out_negative.conv.weight[:, :i], net.out_negative.conv.bias))
            torch.testing.assert_close(net._signed_readout(x[:, :i]), want, rtol=1e-5, atol=1e-5)  # float32 order


def test_one_channel_head_matches_a_convolution():
    torch.manual_seed(0)
    conv = SlimConv2d(16, 1, 1, slim_out=False)
    x = torch.randn(2, 16, 9, 11)
    one = x[1:2].contiguous(memory_format=torch.channels_last)  # one image, in another layout
    for rho in (0.5, 0.25, 0.125):  # 8, 4 and 2 channels: the weighted sum
        conv.rho = rho
        i = active(16, rho)
        assert conv.is_readout() and i <= READOUT_MAX_INPUTS
        want = torch.nn.functional.conv2d(x[:, :i], conv.conv.weight[:, :i], conv.conv.bias)
        # float32 sums in another order: a few ulps of values of order 1
        torch.testing.assert_close(conv(x[:, :i]), want, rtol=1e-5, atol=1e-5)
        # the same floats for an image alone, in any layout, as in a batch: the cache predicts in
        # batches, the live backend one image at a time, and their observations must agree to the
        # centimetre (a reduction over 8 channels failed this; tests/nav/test_env.py checks the whole network)
        assert torch.equal(conv(one[:, :i]), conv(x[:, :i])[1:2])
    # its gradients are the convolution's
    conv.rho = 0.5
    xg = x[:, :8].clone().requires_grad_()
    conv(xg).square().sum().backward()
    grads = [t.grad.clone() for t in (xg, conv.conv.weight, conv.conv.bias)]
    for t in (xg, conv.conv.weight, conv.conv.bias):
        t.grad = None
    torch.nn.functional.conv2d(xg, conv.conv.weight[:, :8], conv.conv.bias).square().sum().backward()
    for got, t in zip(grads, (xg, conv.conv.weight, conv.conv.bias), strict=True):
        torch.testing.assert_close(got, t.grad, rtol=1e-4, atol=1e-5)  # float32 sums in another order
    conv.rho = 1.0  # 16 inputs: more than READOUT_MAX_INPUTS, a convolution
    assert not conv.is_readout()
    torch.testing.assert_close(conv(x), torch.nn.functional.conv2d(x, conv.conv.weight, conv.conv.bias))


def test_one_network_spec_is_what_the_network_the_folder_and_the_price_read():
    from cadence_bullet.perception.network import NetworkSpec

    spec = NetworkSpec(64, (0.125, 1.0, 0.5), min_channels=4, image_skip=True, signed_head=True)
    assert spec.rhos == (1.0, 0.5, 0.125)  # sorted largest first, as the network holds them
    net = SlimmableDepthNet.from_spec(spec)
    assert net.spec == spec and NetworkSpec.from_json(net.config()) == spec
    assert spec.priced_size_at(0.125, 72, 128) == priced_size(64, 0.125, 4, 72, 128, image_skip=True, signed_head=True)
    # a config.json written before the switches existed means the paper's network
    assert NetworkSpec.from_json({"alpha": 64, "rhos": [1.0], "max_depth": 255.0}) == NetworkSpec(64, (1.0,))
    with pytest.raises(KeyError, match="unknown network keys"):
        NetworkSpec.from_json({"alpha": 64, "rhos": [1.0], "wings": 2})
