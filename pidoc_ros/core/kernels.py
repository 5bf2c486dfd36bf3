"""The whole network's forward pass and adjoint as one C kernel (`_kernels.c`), built on first use.

Layer by layer, an evaluation of the network is a dozen passes over megabytes of
activations and is bound by memory traffic; the kernel takes the points in blocks that
stay in cache through every layer, which leaves arithmetic (see `_kernels.c`). Built with
the system C compiler into a per-user cache and loaded with ctypes (which releases the GIL
during a call). Without a compiler, on another device, or with PIDOC_KERNELS=torch, the
network uses plain tensor operations: same math.
"""
from __future__ import annotations

import ctypes
import functools
import hashlib
import logging
import os
import platform
import shutil
import subprocess
import tempfile
from importlib import resources
from pathlib import Path

import torch

COMPILE = [
    "-O3", "-march=native",
    # -ffast-math lets GCC call glibc's vector tanh (libmvec) on whole vectors of points, which
    # it may only do without errno and with relaxed IEEE rules; the sums' order stays fixed
    # by the kernel's own loops, so runs still repeat bit for bit
    "-ffast-math",
    "-fopenmp", "-fPIC", "-c"]
if platform.machine() in ("x86_64", "AMD64"):
    COMPILE.append("-mprefer-vector-width=512")     # tanh on full AVX-512 vectors where there

TYPES = {torch.float32: ("float", "f32", ctypes.c_float),
         torch.float64: ("double", "f64", ctypes.c_double)}
# linked apart: -ffast-math at link time would add crtfastmath, which switches on
# flush-to-zero for the whole process when the library loads
LINK = ["-shared", "-fopenmp"]
log = logging.getLogger(__name__)


def _cpu_identity() -> str:
    try:
        info = Path("/proc/cpuinfo").read_text()
        return next((line for line in info.splitlines() if line.startswith("flags")), "")
    except OSError:
        return platform.processor()


class _Unavailable(Exception):
    """No C compiler: the tensor operations, as designed."""


class BuildError(Exception):
    """A compiler is there, but the kernel did not compile, link or load: a fault."""


def _call_type(real) -> type[ctypes.Structure]:
    """`NetworkCall` of _kernels.c, field by field, for one floating type."""
    array = ctypes.POINTER(real)
    return type(f"NetworkCall_{real.__name__}", (ctypes.Structure,), {"_fields_": [
        ("theta", array), ("widths", ctypes.POINTER(ctypes.c_long)), ("maps", ctypes.c_long),
        ("streams", array), ("n", ctypes.c_long), ("x", array), ("adjoint", array),
        ("grad", array), ("threads", ctypes.c_int)]})


CALLS = {dtype: _call_type(real) for dtype, (_, _, real) in TYPES.items()}


@functools.cache
def _library() -> ctypes.CDLL | None:
    if os.environ.get("PIDOC_KERNELS", "c") == "torch":
        return None
    try:
        return _loaded_library()
    except (_Unavailable, BuildError) as error:
        log.warning("the network's C kernel is unavailable, so it runs as tensor operations "
                    "(about 3x slower): %s", error)
        return None


def _loaded_library() -> ctypes.CDLL:
    """The kernel, built if need be; raises `_Unavailable` without a compiler, `BuildError`
    when one is there and the build or the load fails."""
    try:
        library = ctypes.CDLL(str(_built_library()))
    except (OSError, subprocess.SubprocessError) as error:
        raise BuildError(str(error)) from error
    for dtype, (_, suffix, _) in TYPES.items():
        entry = getattr(library, f"network_{suffix}")
        entry.argtypes = [ctypes.POINTER(CALLS[dtype])]
        entry.restype = ctypes.c_int
    return library


def path(dtype: torch.dtype, device: str = "cpu") -> str:
    """Which path computes a network of this type there: "c" (the kernel) or "torch"."""
    return "c" if device == "cpu" and dtype in TYPES and _library() is not None else "torch"


def compiler() -> str | None:
    """The C compiler the kernel is built with ($CC, else cc or gcc), where there is one."""
    named = os.environ.get("CC")
    return shutil.which(named) if named else shutil.which("cc") or shutil.which("gcc")


def _built_library() -> Path:
    """The library for this source, compiler and CPU, built into the cache if not there."""
    compiler_path = compiler()
    if compiler_path is None:
        raise _Unavailable("no C compiler ($CC, cc or gcc)")
    version = subprocess.run([compiler_path, "--version"], capture_output=True, text=True,
                             timeout=30).stdout
    source = resources.files("pidoc_ros.core").joinpath("_kernels.c").read_bytes()
    settings = "\0".join([version, compiler_path, *COMPILE, *LINK,
                          repr(sorted(name for name, _, _ in TYPES.values())),
                          platform.machine(), _cpu_identity()])
    key = hashlib.sha256(source + b"\0" + settings.encode()).hexdigest()[:16]
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "pidoc_ros"
    path = cache / f"kernels-{key}.so"
    if path.exists():
        return path
    cache.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=cache) as tmp:
        (Path(tmp) / "kernels.c").write_bytes(source)
        objects = [f"{suffix}.o" for _, suffix, _ in TYPES.values()]
        steps = [[compiler_path, *COMPILE, f"-DREAL={real}", f"-DSUFFIX={suffix}", "kernels.c",
                  "-o", f"{suffix}.o"] for real, suffix, _ in TYPES.values()]
        for step in [*steps, [compiler_path, *LINK, *objects, "-o", "kernels.so", "-lm"]]:
            done = subprocess.run(step, cwd=tmp, capture_output=True, text=True, timeout=120)
            if done.returncode != 0:
                raise BuildError(f"the build failed: {done.stderr.strip()[-500:]}")
        os.replace(Path(tmp) / "kernels.so", path)    # whole or not at all, for parallel builds
    return path


def usable(tensor: torch.Tensor) -> bool:
    return path(tensor.dtype, tensor.device.type) == "c"


def _run(theta: torch.Tensor, widths: list[int], streams: torch.Tensor,
         x: torch.Tensor | None = None, adjoint: torch.Tensor | None = None,
         grad: torch.Tensor | None = None) -> None:
    """One kernel call; every array checked against the C contract first, since a mismatch
    there would be a crash, not an exception."""
    dtype, n = theta.dtype, streams.shape[1]
    size = sum(rows * cols + rows for rows, cols in zip(widths[1:], widths[:-1]))
    real = ctypes.POINTER(TYPES[dtype][2])

    def pointer(name, tensor, shape):
        if tensor is None:
            return None
        if tensor.dtype != dtype or tensor.device.type != "cpu" or not tensor.is_contiguous():
            raise ValueError(f"{name} must be a contiguous CPU tensor of {dtype} (got "
                             f"{tensor.dtype} on {tensor.device}, contiguous: "
                             f"{tensor.is_contiguous()})")
        if tuple(tensor.shape) != shape:
            raise ValueError(f"{name} must have shape {shape} (got {tuple(tensor.shape)})")
        return ctypes.cast(tensor.data_ptr(), real)

    call = CALLS[dtype](
        theta=pointer("theta", theta, (size,)),
        widths=(ctypes.c_long * len(widths))(*widths), maps=len(widths) - 1,
        streams=pointer("streams", streams, (3, n, 1)), n=n,
        x=pointer("x", x, (3, n)), adjoint=pointer("adjoint", adjoint, (3, n)),
        grad=pointer("grad", grad, (size,)), threads=torch.get_num_threads())
    if not getattr(_library(), f"network_{TYPES[dtype][1]}")(ctypes.byref(call)):
        raise MemoryError("out of memory for the network kernel's buffers")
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
