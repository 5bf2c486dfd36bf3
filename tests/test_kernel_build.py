"""The network's C kernel is built at install time, optionally: an install with a compiler
has it, one without still installs (and the network runs as tensor operations), and a
library that is not the build of these sources is never called."""
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
import torch
from conftest import fused_available

from pidoc_ros.core import kernel_build, kernels

ROOT = Path(__file__).resolve().parent.parent
PROJECT = ["pyproject.toml", "setup.py", "setup.cfg", "README.md", "package.xml", "resource",
           "config", "pidoc_ros"]


def test_the_installed_kernel_is_the_build_of_these_sources_for_this_cpu():
    fused_available()
    library = kernels.loaded_library()
    assert library.pidoc_build_id
    assert kernels.path(torch.float32) == kernels.path(torch.float64) == "c"


@pytest.mark.graph
def test_a_library_built_from_other_sources_is_refused_with_the_remedy(tmp_path):
    fused_available()
    for name in kernel_build.SOURCES:
        shutil.copy(kernel_build.HERE / name, tmp_path / name)
    changed = tmp_path / "_kernels.c"
    changed.write_text(changed.read_text() + "\n/* another version */\n")
    kernel_build.build(tmp_path / "other.so", directory=tmp_path)
    with pytest.raises(kernels.KernelUnavailable) as refused:
        kernels.loaded_library(tmp_path / "other.so")
    assert "other.so was built from other sources or for another CPU" in str(refused.value)
    assert str(refused.value).endswith(kernels.REBUILD)
    assert kernels.loaded_library(kernels.LIBRARY)              # the installed one still is


@pytest.mark.graph
@pytest.mark.parametrize("compiler", ["none", "the system's"])
def test_a_wheel_carries_the_kernel_where_a_compiler_built_it_and_installs_without(
        tmp_path, compiler):
    if compiler != "none":
        fused_available()
    source = tmp_path / "source"
    source.mkdir()
    for name in PROJECT:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, source / name,
                            ignore=shutil.ignore_patterns(kernel_build.LIBRARY_NAME,
                                                          "__pycache__"))
        else:
            shutil.copy(ROOT / name, source / name)
    cc = {"CC": str(tmp_path / "no-such-cc")} if compiler == "none" else {}
    done = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-v", "--no-deps", "--no-build-isolation",
         "--disable-pip-version-check", "-w", str(tmp_path / "wheels"), str(source)],
        capture_output=True, text=True, timeout=300, env={**os.environ, **cc})
    assert done.returncode == 0, done.stdout + done.stderr
    (wheel,) = (tmp_path / "wheels").glob("pidoc_ros-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert "pidoc_ros/core/kernels.py" in names and "pidoc_ros/core/_kernels.c" in names
    built = f"pidoc_ros/core/{kernel_build.LIBRARY_NAME}" in names
    assert built == (compiler != "none")
    assert ("no C compiler ($CC, cc or gcc)" in done.stdout + done.stderr) == (not built)


@pytest.mark.graph
def test_the_build_step_loads_as_setuptools_loads_it_before_the_package_is_importable(
        tmp_path):
    """pyproject's cmdclass: setuptools executes kernel_setup.py by its path, in a build
    environment where pidoc_ros is not importable (here: no site, so no editable finder)."""
    import setuptools

    site = Path(setuptools.__file__).resolve().parent.parent
    setup_module = kernel_build.HERE / "kernel_setup.py"
    probe = (f"import sys; sys.path.append({str(site)!r}); import importlib.util as u; "
             f"s = u.spec_from_file_location('kernel_setup', {str(setup_module)!r}); "
             "m = u.module_from_spec(s); s.loader.exec_module(m); "
             "assert 'pidoc_ros' not in sys.modules; print(m.BuildWithKernel.__mro__[1].__name__)")
    done = subprocess.run([sys.executable, "-S", "-c", probe], cwd=tmp_path,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout == "build_py\n"
