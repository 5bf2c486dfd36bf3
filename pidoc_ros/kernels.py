"""Fused CPU kernels for the tanh layers (`_kernels.c`), compiled on first use.

The same few lines of `network.py`, done in one pass over memory instead of about ten
tensor operations; an evaluation is memory-bound, so this is most of what separates it
from the arithmetic limit. Built with the system C compiler into a per-user cache and
loaded with ctypes (which releases the GIL during a call). Without a compiler, on another
device, or with PIDOC_KERNELS=torch, the network uses plain tensor operations: same math.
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
# linked apart: -ffast-math at link time would add crtfastmath, which switches on
# flush-to-zero for the whole process when the library loads
LINK = ["-shared", "-fopenmp"]
SUFFIX = {torch.float32: "f32", torch.float64: "f64"}
log = logging.getLogger(__name__)


def _cpu_identity() -> str:
    try:
        info = Path("/proc/cpuinfo").read_text()
        return next((line for line in info.splitlines() if line.startswith("flags")), "")
    except OSError:
        return platform.processor()


@functools.cache
def _library() -> ctypes.CDLL | None:
    if os.environ.get("PIDOC_KERNELS", "fused") == "torch":
        return None
    compiler = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        log.info("no C compiler: the network uses plain tensor operations")
        return None
    source = resources.files("pidoc_ros").joinpath("_kernels.c").read_bytes()
    key = hashlib.sha256(b"\0".join([source, " ".join([compiler, *COMPILE, *LINK]).encode(),
                                     platform.machine().encode(),
                                     _cpu_identity().encode()])).hexdigest()[:16]
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "pidoc_ros"
    path = cache / f"kernels-{key}.so"
    if not path.exists():
        cache.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=cache) as tmp:
            (Path(tmp) / "kernels.c").write_bytes(source)
            built = Path(tmp) / "kernels.so"
            for step in ([compiler, *COMPILE, "kernels.c", "-o", "kernels.o"],
                         [compiler, *LINK, "kernels.o", "-o", built.name, "-lm"]):
                done = subprocess.run(step, cwd=tmp, capture_output=True, text=True, timeout=120)
                if done.returncode != 0:
                    break
            if done.returncode != 0:
                log.warning("fused kernels failed to build, using tensor operations: %s",
                            done.stderr.strip()[-500:])
                return None
            os.replace(built, path)               # whole or not at all, for parallel builds
    library = ctypes.CDLL(str(path))
    pointer, long, integer = ctypes.c_void_p, ctypes.c_long, ctypes.c_int
    for suffix in SUFFIX.values():
        getattr(library, f"tanh_forward_{suffix}").argtypes = [pointer] * 3 + [long, long, integer]
        getattr(library, f"tanh_adjoint_{suffix}").argtypes = [pointer] * 4 + [long, long, integer]
    return library


def usable(tensor: torch.Tensor) -> bool:
    return tensor.device.type == "cpu" and tensor.dtype in SUFFIX and _library() is not None


def tanh_forward(z: torch.Tensor, bias: torch.Tensor, out: torch.Tensor) -> None:
    """z (3, N, K) -> out (y, y', y''); z becomes (y z', z', r). All contiguous."""
    _, rows, cols = z.shape
    getattr(_library(), f"tanh_forward_{SUFFIX[z.dtype]}")(
        z.data_ptr(), bias.contiguous().data_ptr(), out.data_ptr(), rows, cols,
        torch.get_num_threads())


def tanh_adjoint(adjoint: torch.Tensor, out: torch.Tensor, z: torch.Tensor,
                 pulled: torch.Tensor) -> None:
    _, rows, cols = z.shape
    getattr(_library(), f"tanh_adjoint_{SUFFIX[z.dtype]}")(
        adjoint.contiguous().data_ptr(), out.data_ptr(), z.data_ptr(), pulled.data_ptr(),
        rows, cols, torch.get_num_threads())
