"""The whole network's forward pass and adjoint as one C kernel (`_kernels.c`), built at install.

Layer by layer, an evaluation of the network is a dozen passes over megabytes of
activations and is bound by memory traffic; the kernel takes the points in blocks that
stay in cache through every layer, which leaves arithmetic (see `_kernels.c`). For PIDOC's
loss one call (`PidocGradient`) also takes the loss's adjoint point by point (`_loss.c`),
so that an evaluation is the forward pass and the way back once each, with float64
parameters in and the float64 gradient out, and no autograd in between. Built at install
time (`kernel_build.py`, `kernel_setup.py`) and loaded with ctypes, which releases
the GIL during a call. Where the install had no compiler, where the library is not the one
for these sources and this CPU, on another device, or with PIDOC_KERNELS=torch, the network
uses plain tensor operations: same math.
"""
from __future__ import annotations

import ctypes
import functools
import logging
import os

import numpy as np
import torch

from . import kernel_build

C_TYPES = {"float": ctypes.c_float, "double": ctypes.c_double}
TYPES = {dtype: (real, suffix, C_TYPES[real])
         for dtype, (real, suffix) in zip((torch.float32, torch.float64), kernel_build.REALS)}
LIBRARY = kernel_build.HERE / kernel_build.LIBRARY_NAME     # built by the install
REBUILD = "reinstall the package to rebuild it: pip install -e . (scripts/setup-venv)"
log = logging.getLogger(__name__)


class KernelUnavailable(Exception):
    """Why the network runs as tensor operations: no library was built, or it is not this
    installation's."""


def _loss_type(real) -> type[ctypes.Structure]:
    """`struct PidocLoss` of _loss.c, field by field, for one floating type."""
    array = ctypes.POINTER(real)
    return type(f"PidocLoss_{real.__name__}", (ctypes.Structure,), {"_fields_": [
        ("x_data", array), ("x_desired", array), ("x_ddot_desired", array),
        ("data_factor", real), ("x_initial", real), ("data_weight", real),
        ("desired_weight", real), ("decoupled", ctypes.c_int)]})


LOSSES = {dtype: _loss_type(real) for dtype, (_, _, real) in TYPES.items()}


def _call_type(real, loss) -> type[ctypes.Structure]:
    """`NetworkCall` of _kernels.c, field by field, for one floating type."""
    array, doubles = ctypes.POINTER(real), ctypes.POINTER(ctypes.c_double)
    return type(f"NetworkCall_{real.__name__}", (ctypes.Structure,), {"_fields_": [
        ("theta", array), ("theta64", doubles), ("widths", ctypes.POINTER(ctypes.c_long)),
        ("maps", ctypes.c_long), ("streams", array), ("n", ctypes.c_long), ("x", array),
        ("adjoint", array), ("loss", ctypes.POINTER(loss)), ("grad", array),
        ("grad64", doubles), ("threads", ctypes.c_int)]})


CALLS = {dtype: _call_type(real, LOSSES[dtype]) for dtype, (_, _, real) in TYPES.items()}


@functools.cache
def _library() -> ctypes.CDLL | None:
    if os.environ.get("PIDOC_KERNELS", "c") == "torch":
        return None
    try:
        return loaded_library()
    except KernelUnavailable as error:
        log.warning("the network's C kernel is unavailable, so it runs as tensor operations "
                    "(about 3x slower): %s", error)
        return None


def loaded_library(path=None) -> ctypes.CDLL:
    """The library at `path` (the installed one by default), checked to be the build of
    these sources for this CPU; raises KernelUnavailable."""
    path = path or LIBRARY
    if not path.exists():
        raise KernelUnavailable(f"no kernel was built when the package was installed (no C "
                                f"compiler then?); {REBUILD}")
    try:
        library = ctypes.CDLL(str(path))
        identify = getattr(library, kernel_build.BUILD_ID_ENTRY)
    except (OSError, AttributeError) as error:
        raise KernelUnavailable(f"{path} does not load: {error}; {REBUILD}") from error
    identify.restype = ctypes.c_char_p
    built, wanted = identify().decode(), kernel_build.build_id()
    if built != wanted:
        raise KernelUnavailable(f"{path.name} was built from other sources or for another CPU "
                                f"(build {built}, these sources here {wanted}); {REBUILD}")
    for dtype, (_, suffix, _) in TYPES.items():
        entry = getattr(library, f"network_{suffix}")
        entry.argtypes = [ctypes.POINTER(CALLS[dtype])]
        entry.restype = ctypes.c_int
    return library


def path(dtype: torch.dtype, device: str = "cpu") -> str:
    """Which path computes a network of this type there: "c" (the kernel) or "torch"."""
    return "c" if device == "cpu" and dtype in TYPES and _library() is not None else "torch"


def usable(tensor: torch.Tensor) -> bool:
    return path(tensor.dtype, tensor.device.type) == "c"


def _checked(name: str, tensor: torch.Tensor | None, dtype: torch.dtype, shape: tuple):
    """A pointer to the tensor's data once it keeps the C contract (a mismatch there would
    be a crash, not an exception); None for None."""
    if tensor is None:
        return None
    if tensor.dtype != dtype or tensor.device.type != "cpu" or not tensor.is_contiguous():
        raise ValueError(f"{name} must be a contiguous CPU tensor of {dtype} (got "
                         f"{tensor.dtype} on {tensor.device}, contiguous: "
                         f"{tensor.is_contiguous()})")
    if tuple(tensor.shape) != shape:
        raise ValueError(f"{name} must have shape {shape} (got {tuple(tensor.shape)})")
    return ctypes.cast(tensor.data_ptr(), ctypes.POINTER(TYPES[dtype][2]))


def _parameter_count(widths: list[int]) -> int:
    return sum(rows * cols + rows for rows, cols in zip(widths[1:], widths[:-1]))


def _call(dtype: torch.dtype, widths: list[int], streams: torch.Tensor, **arrays):
    """A NetworkCall for these widths and input streams (3, n, 1); `arrays` fills the
    other fields (theta, x, adjoint, grad, as tensors)."""
    n = streams.shape[1]
    shapes = {"theta": (_parameter_count(widths),), "grad": (_parameter_count(widths),),
              "x": (3, n), "adjoint": (3, n)}
    return CALLS[dtype](
        widths=(ctypes.c_long * len(widths))(*widths), maps=len(widths) - 1,
        streams=_checked("streams", streams, dtype, (3, n, 1)), n=n,
        threads=torch.get_num_threads(),
        **{name: _checked(name, tensor, dtype, shapes[name]) for name, tensor in arrays.items()})


def _invoke(dtype: torch.dtype, call) -> None:
    if not getattr(_library(), f"network_{TYPES[dtype][1]}")(ctypes.byref(call)):
        raise MemoryError("out of memory for the network kernel's buffers")


def _run(theta: torch.Tensor, widths: list[int], streams: torch.Tensor, **arrays) -> None:
    """One kernel call in theta's type, the other arrays (x, adjoint, grad) as given."""
    _invoke(theta.dtype, _call(theta.dtype, widths, streams, theta=theta, **arrays))


def network_forward(theta: torch.Tensor, widths: list[int], streams: torch.Tensor) -> torch.Tensor:
    """(x, x', x'') of shape (3, N) from the input streams (3, N, 1)."""
    theta = theta.detach().contiguous()
    streams = streams.to(theta.dtype).contiguous()
    x = torch.empty(3, streams.shape[1], dtype=theta.dtype)
    _run(theta, widths, streams, x=x)
    return x


def network_backward(theta: torch.Tensor, widths: list[int], streams: torch.Tensor,
                     adjoint: torch.Tensor) -> torch.Tensor:
    """The gradient in theta of sum(adjoint * x), x the (3, N) output."""
    theta = theta.detach().contiguous()
    grad = torch.empty_like(theta)
    _run(theta, widths, streams.to(theta.dtype).contiguous(),
         adjoint=adjoint.to(theta.dtype).contiguous(), grad=grad)
    return grad


class PidocGradient:
    """PIDOC's loss on one window as one kernel call: float64 parameters in, the trajectory
    (x, x', x'') and the float64 gradient out. The weights say what reaches each sample of
    each term (`loss.adjoint_weights`); the arrays are the window's, in the network's type."""

    def __init__(self, widths: list[int], streams: torch.Tensor, x_data: torch.Tensor,
                 desired: tuple[torch.Tensor, torch.Tensor], *, data_factor: float,
                 x_initial: float, data_weight: float, desired_weight: float,
                 decoupled: bool):
        self.dtype, self.n = streams.dtype, streams.shape[1]
        self.size = _parameter_count(widths)
        self._arrays = (streams.contiguous(), *(a.contiguous() for a in (x_data, *desired)))
        streams, *loss_arrays = self._arrays          # kept alive with the pointers into them
        self._loss = LOSSES[self.dtype](
            *(_checked(name, array, self.dtype, (self.n,)) for name, array in
              zip(("x_data", "x_desired", "x_ddot_desired"), loss_arrays)),
            data_factor, x_initial, data_weight, desired_weight, int(decoupled))
        self._call = _call(self.dtype, widths, streams)
        self._call.loss = ctypes.pointer(self._loss)

    def __call__(self, theta) -> tuple[torch.Tensor, np.ndarray]:
        theta = np.ascontiguousarray(theta, dtype=np.float64)
        if theta.shape != (self.size,):
            raise ValueError(f"theta must have shape ({self.size},) (got {theta.shape})")
        x = torch.empty(3, self.n, dtype=self.dtype)
        grad = np.empty(self.size)
        self._call.theta64 = theta.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        self._call.grad64 = grad.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        self._call.x = _checked("x", x, self.dtype, (3, self.n))
        self._call.threads = torch.get_num_threads()
        _invoke(self.dtype, self._call)
        return x, grad
