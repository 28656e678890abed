"""Numba's cache is keyed on the whole source: an edit of one module invalidates the compiled callers in others."""

from __future__ import annotations

import subprocess
import sys

from numba.core import config

from impact_gym import jit_cache


def _tree(root, kernel_body: str):
    (root / "pkg").mkdir(exist_ok=True)
    (root / "pkg" / "caller.py").write_text("from .kernel import f\n")
    (root / "pkg" / "kernel.py").write_text(kernel_body)
    return root / "pkg"


def test_digest_changes_with_any_source_file(tmp_path, monkeypatch):
    monkeypatch.setattr(jit_cache, "_PACKAGE", _tree(tmp_path, "def f(x):\n    return x\n"))
    before = jit_cache.source_digest()
    assert jit_cache.source_digest() == before  # deterministic
    _tree(tmp_path, "def f(x):\n    return 2 * x\n")  # only the callee changes, as after a kernel edit
    assert jit_cache.source_digest() != before


def test_configure_uses_the_user_base_and_the_digest(tmp_path, monkeypatch):
    monkeypatch.setattr(config, "CACHE_DIR", config.CACHE_DIR)  # restored after the test
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    path = jit_cache.configure()
    assert path == str(tmp_path / jit_cache.source_digest())
    assert path == config.CACHE_DIR


def test_importing_the_package_configures_numba_first():
    code = ("import impact_gym, numba.core.config as c; from impact_gym import jit_cache; "
            "print(c.CACHE_DIR == jit_cache.CACHE_DIR)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "True"
