"""The native stack: no extension module in the environment links a library this machine lacks."""

from __future__ import annotations

import shutil
import subprocess

import pytest

from ddg import _native


def test_no_extension_of_the_native_stack_has_an_unresolved_library():
    missing = _native.unresolved_libraries()
    report = {lib: f"{min(files)} ({_native.DEBIAN_PACKAGES.get(lib, '?')})"
              for lib, files in missing.items()}  # fmt: skip
    assert report == {}


def test_the_native_check_imports_everything_and_makes_a_gl_context():
    assert _native.check() == []


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc to build a broken library")
def test_a_missing_library_is_named_with_its_debian_package(tmp_path, monkeypatch):
    # a module linked against a library that is then deleted, as open3d without libusb-1.0-0
    pkg = tmp_path / "brokenpkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (tmp_path / "dep.c").write_text("int dep(void) { return 1; }\n")
    (tmp_path / "mod.c").write_text("int dep(void); int use(void) { return dep(); }\n")
    lib = tmp_path / "libddg-gone.so.0"
    subprocess.run(["gcc", "-shared", "-fPIC", "-Wl,-soname,libddg-gone.so.0", "-o", str(lib),
                    str(tmp_path / "dep.c")], check=True)  # fmt: skip
    subprocess.run(["gcc", "-shared", "-fPIC", "-o", str(pkg / "_ext.so"), str(tmp_path / "mod.c"),
                    str(lib)], check=True)  # fmt: skip
    lib.unlink()
    monkeypatch.syspath_prepend(str(tmp_path))
    missing = _native.unresolved_libraries(("brokenpkg",))
    found = {k: sorted(v) for k, v in missing.items()}
    assert found == {"libddg-gone.so.0": [str(pkg / "_ext.so")]}
    assert _native._hint("libusb-1.0.so.0") == "apt-get install libusb-1.0-0"
