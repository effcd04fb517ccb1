"""The native stack's own check: every shared library the wheels link is on this machine.

Wheels such as open3d, mujoco and torch link system libraries that a bare Debian lacks (open3d
needs ``libusb-1.0.so.0`` from ``libusb-1.0-0``). ``python -m ddg._native`` (run by
``scripts/setup-system.sh`` through ``make setup``) imports each native package, makes an
offscreen MuJoCo GL context, and on any failure prints which shared library is missing and which
Debian package provides it, then exits non-zero. ``tests/test_native.py`` runs
:func:`unresolved_libraries` over the extension modules in the environment, so a missing package
fails CI by name.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

__all__ = ["DEBIAN_PACKAGES", "NATIVE_PACKAGES", "check", "unresolved_libraries"]

NATIVE_PACKAGES: tuple[str, ...] = ("open3d", "mujoco", "torch", "viser", "rerun", "coacd")
"""Packages with compiled parts that ddg imports."""

DEBIAN_PACKAGES: dict[str, str] = {
    "libusb-1.0.so.0": "libusb-1.0-0",
    "libOSMesa.so.8": "libosmesa6",
    "libEGL.so.1": "libegl1",
    "libEGL_mesa.so.0": "libegl-mesa0",
    "libGL.so.1": "libgl1",
    "libGLX.so.0": "libglx0",
    "libOpenGL.so.0": "libopengl0",
    "libgomp.so.1": "libgomp1",
    "libX11.so.6": "libx11-6",
    "libXext.so.6": "libxext6",
    "libXrender.so.1": "libxrender1",
    "libxcb.so.1": "libxcb1",
    "libstdc++.so.6": "libstdc++6",
    "libudev.so.1": "libudev1",
}
"""Shared library → the Debian package (12 and 13) that provides it."""

_NOT_FOUND = re.compile(r"^\s*(\S+)\s+=>\s+not found", re.MULTILINE)
_LINKED_PACKAGES = (
    *NATIVE_PACKAGES,
    "rerun_bindings",
    "manifold3d",
    "skimage",
    "fast_simplification",
)
# plug-ins that load only through open3d.ml.torch / open3d.ml.tf, which ddg never imports
_OPTIONAL_EXTENSIONS = frozenset({"open3d_torch_ops.so", "open3d_tf_ops.so"})
# the GPU driver: there only on a machine with one, and torch loads it lazily
_DRIVER = re.compile(r"^lib(cuda|nvidia-[\w-]+)\.so")


def _extension_files(package: str) -> list[Path]:
    spec = importlib.util.find_spec(package)
    if spec is None or spec.origin is None:
        return []
    if not spec.submodule_search_locations:  # a lone extension module, not a package folder
        return [Path(spec.origin)] if ".so" in Path(spec.origin).name else []
    root = Path(spec.origin).parent
    return sorted(p for p in root.rglob("*.so*") if p.is_file() and ".so" in p.name)


def unresolved_libraries(packages: tuple[str, ...] = _LINKED_PACKAGES) -> dict[str, set[str]]:
    """{missing shared library: extension files that need it} over ``packages``' ``.so`` files.

    Runs ``ldd`` on each file with the package's own folders on the library path, as the package's
    rpath would resolve them; only libraries that nothing resolves are reported. open3d's ML
    plug-ins (never imported by ddg) and the GPU driver's own libraries are not counted.
    """
    missing: dict[str, set[str]] = {}
    for package in packages:
        files = _extension_files(package)
        if not files:
            continue
        dirs = sorted({str(f.parent) for f in files})
        env = dict(os.environ)
        env["LD_LIBRARY_PATH"] = ":".join([*dirs, env.get("LD_LIBRARY_PATH", "")])
        for f in files:
            if f.name in _OPTIONAL_EXTENSIONS:
                continue
            out = subprocess.run(["ldd", str(f)], capture_output=True, text=True, env=env).stdout
            for lib in _NOT_FOUND.findall(out):
                if _DRIVER.match(lib):
                    continue
                missing.setdefault(lib, set()).add(str(f))
    return missing


def _hint(lib: str) -> str:
    pkg = DEBIAN_PACKAGES.get(lib)
    return f"apt-get install {pkg}" if pkg else f"find its package with `apt-file search {lib}`"


def check() -> list[str]:
    """Import each native package and make an offscreen GL context; one message per failure."""
    problems: list[str] = []
    for package in NATIVE_PACKAGES:
        try:
            importlib.import_module(package)
        except Exception as e:  # noqa: BLE001 - any import failure is reported, with its cause
            libs = re.findall(r"(lib[\w.+-]+\.so[\d.]*)", str(e))
            why = "; ".join(f"{lib} is missing ({_hint(lib)})" for lib in libs) or str(e)
            problems.append(f"cannot import {package}: {why}")
    if "mujoco" not in " ".join(problems):
        backend = os.environ.get("MUJOCO_GL", "egl")
        try:
            import mujoco

            ctx = mujoco.GLContext(64, 64)
            ctx.make_current()
            ctx.free()
        except Exception as e:  # noqa: BLE001
            pkg = {"egl": "libegl1 libegl-mesa0", "osmesa": "libosmesa6"}.get(backend, "?")
            problems.append(
                f"mujoco cannot make an offscreen GL context with MUJOCO_GL={backend}: {e} "
                f"(apt-get install {pkg})"
            )
    for lib, files in sorted(unresolved_libraries().items()):
        problems.append(f"{lib} is missing, needed by {min(files)} ({_hint(lib)})")
    return problems


def main() -> int:
    """Print the problems found (nothing when all is well); exit status 1 if any."""
    problems = check()
    for p in problems:
        print(f"ddg native check: {p}", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
