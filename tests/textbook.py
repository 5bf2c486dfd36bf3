"""The textbook routes that the tests hold the network's own against."""
import torch


def autograd_derivatives(net, theta, t):
    """The textbook route: the plain MLP and nested reverse-mode autograd in t."""
    t = t.clone().requires_grad_(True)
    h = (2.0 * (t - net.t_min) / (net.t_max - net.t_min) - 1.0)[:, None]
    params = net.unflatten(theta)
    for index, (weight, bias) in enumerate(params):
        h = h @ weight.T + bias
        if index < len(params) - 1:
            h = torch.tanh(h)
    x = h[:, 0]
    (x_dot,) = torch.autograd.grad(x.sum(), t, create_graph=True)
    (x_ddot,) = torch.autograd.grad(x_dot.sum(), t, create_graph=True)
    return torch.stack([x, x_dot, x_ddot])
