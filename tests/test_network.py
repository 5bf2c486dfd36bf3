import math
import re

import numpy as np
import pytest
import torch
from conftest import fused_available
from textbook import autograd_derivatives

from pidoc_ros.core import kernels
from pidoc_ros.core.network import TrajectoryNet

NEEDS_CUDA = pytest.mark.skipif(not torch.cuda.is_available(),
                                reason="no CUDA device on this machine")


def perturbed_net(layers, neurons, seed=0):
    net = TrajectoryNet(layers, neurons, 0.0, 30.0, "float64")
    generator = torch.Generator().manual_seed(seed)
    theta = net.initial_parameters(seed) + 0.3 * torch.randn(net.size, generator=generator,
                                                             dtype=torch.float64)
    return net, theta


@pytest.mark.parametrize("layers, neurons", [(1, 7), (3, 5), (6, 30)])
def test_derivatives_match_nested_autograd(layers, neurons, network_path):
    net, theta = perturbed_net(layers, neurons)
    t = torch.linspace(0.0, 30.0, 301, dtype=torch.float64)
    ours = net(theta, net.input_streams(t))
    reference = autograd_derivatives(net, theta, t)
    assert torch.max(torch.abs(ours - reference)) < 1e-10


@pytest.mark.parametrize("layers", [1, 2, 4])
def test_parameter_gradient_passes_gradcheck(layers, network_path):
    net, theta = perturbed_net(layers, 4, seed=layers)
    streams = net.input_streams(torch.linspace(0.0, 30.0, 9, dtype=torch.float64))
    theta.requires_grad_(True)
    assert torch.autograd.gradcheck(lambda p: net(p, streams), (theta,))


def weighted_square_grad(net, theta, t, fn=None):
    """The gradient of a loss on all three of (x, x', x'')."""
    fn = fn or (lambda p: net(p, net.input_streams(t)))
    weights = torch.randn(3, t.numel(), dtype=torch.float64,
                          generator=torch.Generator().manual_seed(1)).to(theta.device)
    params = theta.clone().requires_grad_(True)
    (grad,) = torch.autograd.grad((weights * fn(params) ** 2).sum(), params)
    return grad


@pytest.mark.parametrize("layers, neurons, points",
                         [(6, 30, 200), (2, 7, 1001), (1, 1, 3), (2, 12, 256), (3, 6, 128)])
def test_parameter_gradient_matches_autograd_of_a_loss_on_all_three(layers, neurons, points,
                                                                     network_path):
    net, theta = perturbed_net(layers, neurons)
    t = torch.linspace(0.0, 30.0, points, dtype=torch.float64)
    ours = weighted_square_grad(net, theta, t)
    reference = weighted_square_grad(net, theta, t, lambda p: autograd_derivatives(net, p, t))
    assert torch.max(torch.abs(ours - reference)) < 1e-10 * max(1.0, ours.abs().max().item())


@pytest.mark.parametrize("points", [9, 3000])
def test_gradient_repeats_exactly_and_hardly_depends_on_the_thread_count(points, network_path):
    net, theta = perturbed_net(6, 30)
    t = torch.linspace(0.0, 30.0, points, dtype=torch.float64)
    threads = torch.get_num_threads()
    try:
        by_threads = {}
        for count in (1, 3):
            torch.set_num_threads(count)
            by_threads[count] = [weighted_square_grad(net, theta, t) for _ in range(2)]
    finally:
        torch.set_num_threads(threads)
    for first, second in by_threads.values():
        assert torch.equal(first, second)
    one, three = by_threads[1][0], by_threads[3][0]
    assert torch.max(torch.abs(one - three)) < 1e-12 * one.abs().max().item()


def test_float32_network_agrees_with_float64(network_path):
    net32 = TrajectoryNet(6, 30, 0.0, 30.0, "float32")
    net64 = TrajectoryNet(6, 30, 0.0, 30.0, "float64")
    t = torch.linspace(0.0, 30.0, 3000, dtype=torch.float64)
    out32 = net32(net32.initial_parameters(0), net32.input_streams(t))
    out64 = net64(net64.initial_parameters(0), net64.input_streams(t))
    assert out32.dtype == torch.float32
    assert torch.max(torch.abs(out32.double() - out64)) < 1e-4


def test_initialisation_is_seeded_truncated_xavier_with_zero_biases():
    net = TrajectoryNet(6, 30, 0.0, 30.0, "float64")
    theta = net.initial_parameters(0)
    assert net.size == theta.numel() == 60 + 5 * 930 + 31
    torch.testing.assert_close(theta, net.initial_parameters(0), rtol=0, atol=0)
    assert not torch.equal(theta, net.initial_parameters(1))
    for weight, bias in net.unflatten(theta):
        std = math.sqrt(2.0 / sum(weight.shape))
        assert torch.all(bias == 0)
        assert torch.all(weight.abs() <= 2 * std)
        if weight.numel() == 900:
            # a normal truncated at 2 sigma has a deviation of 0.88 sigma
            assert weight.std().item() == pytest.approx(0.88 * std, rel=0.1)


@pytest.mark.parametrize("device", ["cpu", pytest.param("cuda", marks=NEEDS_CUDA)])
def test_the_kernel_and_tensor_operations_give_the_same_network_and_gradient(device, request):
    fused_available()
    net, theta = perturbed_net(6, 30, seed=2)
    t = torch.linspace(0.0, 30.0, 500, dtype=torch.float64)
    fused = net(theta, net.input_streams(t)), weighted_square_grad(net, theta, t)
    if device == "cpu":                   # on a GPU the tensor operations are the only path
        request.getfixturevalue("tensor_operations")
    there = TrajectoryNet(6, 30, 0.0, 30.0, "float64", device)
    assert there.kernel == "torch"
    theta = theta.to(device)
    tensor_ops = there(theta, there.input_streams(t)), weighted_square_grad(there, theta, t)
    for ours, theirs in zip(fused, tensor_ops):
        assert theirs.device.type == device
        theirs = theirs.cpu()
        assert torch.max(torch.abs(ours - theirs)) < 1e-12 * max(1.0, theirs.abs().max().item())


def test_float32_gradient_agrees_with_float64(network_path):
    net64, theta = perturbed_net(6, 30)
    net32 = TrajectoryNet(6, 30, 0.0, 30.0, "float32")
    t = torch.linspace(0.0, 30.0, 3000, dtype=torch.float64)
    grad32 = weighted_square_grad(net32, theta.float(), t)
    grad64 = weighted_square_grad(net64, theta, t)
    assert grad32.dtype == torch.float32
    assert torch.linalg.norm(grad32.double() - grad64) < 1e-5 * torch.linalg.norm(grad64)


def test_time_span_must_be_increasing():
    with pytest.raises(ValueError, match="t_max > t_min"):
        TrajectoryNet(1, 3, 1.0, 1.0)


def test_input_is_scaled_to_minus_one_one():
    net = TrajectoryNet(1, 3, 10.0, 40.0, "float64")
    streams = net.input_streams(torch.tensor([10.0, 25.0, 40.0], dtype=torch.float64))
    np.testing.assert_allclose(streams[0, :, 0].numpy(), [-1.0, 0.0, 1.0])
    np.testing.assert_allclose(streams[1, :, 0].numpy(), [2.0 / 30.0] * 3)
    np.testing.assert_allclose(streams[2, :, 0].numpy(), [0.0] * 3)


def test_loading_the_kernels_leaves_denormals_alone():
    """A -ffast-math link would switch the whole process to flush-to-zero."""
    kernels._library()
    tiny = torch.tensor([1e-38], dtype=torch.float32) * 0.01
    assert tiny.item() > 0.0


@pytest.mark.parametrize("change, message", [
    ({"theta": "short"}, "theta must have shape"),
    ({"theta": "float64"}, "streams must be a contiguous CPU tensor of torch.float64"),
    ({"streams": "strided"}, "streams must be a contiguous CPU tensor"),
    ({"x": "wrong_points"}, "x must have shape (3, 9)"),
])
def test_a_kernel_call_that_breaks_the_c_contract_raises_instead_of_crashing(change, message):
    fused_available()
    net = TrajectoryNet(2, 5, 0.0, 1.0)
    theta = net.initial_parameters(0)
    streams = net.input_streams(torch.linspace(0.0, 1.0, 9)).contiguous()
    arguments = {"theta": theta, "streams": streams, "x": torch.empty(3, 9)}
    bad = {"short": theta[:-1], "float64": theta.double(), "wrong_points": torch.empty(3, 8),
           "strided": torch.empty(3, 18, 1)[:, ::2]}
    arguments.update({name: bad[kind] for name, kind in change.items()})
    with pytest.raises(ValueError, match=re.escape(message)):
        kernels._run(arguments["theta"], net.widths, arguments["streams"], x=arguments["x"])


def test_a_kernel_the_install_did_not_build_fails_the_kernel_tests_instead_of_skipping(
        monkeypatch, tmp_path):
    monkeypatch.setattr(kernels, "LIBRARY", tmp_path / kernels.LIBRARY.name)
    with pytest.raises(kernels.KernelUnavailable, match="no kernel was built when the package "
                                                        "was installed"):
        fused_available()


def test_no_compiler_skips_the_kernel_tests(monkeypatch, tmp_path):
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    with pytest.raises(pytest.skip.Exception, match="no C compiler"):
        fused_available()


def test_which_path_ran_is_known_and_the_fallback_says_why(monkeypatch, caplog, tmp_path):
    assert TrajectoryNet(1, 4, 0.0, 1.0).kernel == ("c" if kernels._library() else "torch")
    assert TrajectoryNet(1, 4, 0.0, 1.0, device="cuda").kernel == "torch"
    monkeypatch.setattr(kernels, "LIBRARY", tmp_path / kernels.LIBRARY.name)
    kernels._library.cache_clear()
    try:
        with caplog.at_level("WARNING"):
            assert kernels.path(torch.float32) == "torch"
            assert kernels.path(torch.float64) == "torch"
        warnings = [r for r in caplog.records if "C kernel is unavailable" in r.getMessage()]
        assert len(warnings) == 1 and "tensor operations" in warnings[0].getMessage()
    finally:
        kernels._library.cache_clear()
