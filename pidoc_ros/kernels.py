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

COMPILE = ["-O3", "-march=native", "-ffast-math", "-fopenmp", "-fPIC", "-c"]
if platform.machine() in ("x86_64", "AMD64"):
    COMPILE.append("-mprefer-vector-width=512")     # tanh on full AVX-512 vectors where there

TYPES = {torch.float32: ("float", "f32"), torch.float64: ("double", "f64")}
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
    pass


@functools.cache
def _library() -> ctypes.CDLL | None:
    if os.environ.get("PIDOC_KERNELS", "fused") == "torch":
        return None
    try:
        library = ctypes.CDLL(str(_built_library()))
    except (_Unavailable, OSError, subprocess.SubprocessError) as error:
        log.warning("the network kernel is unavailable, using tensor operations: %s", error)
        return None
    for _, suffix in TYPES.values():
        entry = getattr(library, f"network_{suffix}")
        entry.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_long, ctypes.c_void_p,
                          ctypes.c_long, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p,
                          ctypes.c_int]
        entry.restype = ctypes.c_int
    return library


def _built_library() -> Path:
    """The library for this source, compiler and CPU, built into the cache if not there."""
    compiler = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        raise _Unavailable("no C compiler")
    version = subprocess.run([compiler, "--version"], capture_output=True, text=True,
                             timeout=30).stdout
    source = resources.files("pidoc_ros").joinpath("_kernels.c").read_bytes()
    settings = "\0".join([version, compiler, *COMPILE, *LINK, repr(sorted(TYPES.values())),
                          platform.machine(), _cpu_identity()])
    key = hashlib.sha256(source + b"\0" + settings.encode()).hexdigest()[:16]
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "pidoc_ros"
    path = cache / f"kernels-{key}.so"
    if path.exists():
        return path
    cache.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=cache) as tmp:
        (Path(tmp) / "kernels.c").write_bytes(source)
        objects = [f"{suffix}.o" for _, suffix in TYPES.values()]
        steps = [[compiler, *COMPILE, f"-DREAL={real}", f"-DSUFFIX={suffix}", "kernels.c",
                  "-o", f"{suffix}.o"] for real, suffix in TYPES.values()]
        for step in [*steps, [compiler, *LINK, *objects, "-o", "kernels.so", "-lm"]]:
            done = subprocess.run(step, cwd=tmp, capture_output=True, text=True, timeout=120)
            if done.returncode != 0:
                raise _Unavailable(f"the build failed: {done.stderr.strip()[-500:]}")
        os.replace(Path(tmp) / "kernels.so", path)    # whole or not at all, for parallel builds
    return path


def usable(tensor: torch.Tensor) -> bool:
    return tensor.device.type == "cpu" and tensor.dtype in TYPES and _library() is not None


def _run(theta: torch.Tensor, widths: list[int], streams: torch.Tensor,
         x: torch.Tensor | None = None, adjoint: torch.Tensor | None = None,
         grad: torch.Tensor | None = None) -> None:
    entry = getattr(_library(), f"network_{TYPES[theta.dtype][1]}")
    pointer = (lambda tensor: None if tensor is None else tensor.data_ptr())
    done = entry(pointer(theta), (ctypes.c_long * len(widths))(*widths), len(widths) - 1,
                 pointer(streams), streams.shape[1], pointer(x), pointer(adjoint), pointer(grad),
                 torch.get_num_threads())
    if not done:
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
