"""The numba settings of the compiled core (quad_env/_jit.py)."""

import llvmlite.binding as llvm
from numba.core import config

from quad_env import _jit


def test_full_vector_width_only_on_avx512_hosts():
    host = llvm.get_host_cpu_features().flatten()
    got = _jit._full_width_features()
    if "+avx512f" in host.split(","):
        assert got == host + ",-prefer-256-bit"
    else:
        assert got is None  # (an unknown feature name would make LLVM print a warning)


def test_user_settings_and_an_existing_target_are_left_alone(monkeypatch):
    monkeypatch.setattr(config, "CPU_FEATURES", "+sse2")
    _jit._use_full_vector_width()
    assert config.CPU_FEATURES == "+sse2"
    monkeypatch.setattr(config, "CPU_FEATURES", None)
    monkeypatch.setattr(config, "CPU_NAME", "generic")
    _jit._use_full_vector_width()
    assert config.CPU_FEATURES is None
    # quad_env is imported, so numba's CPU target exists: its features can no longer change
    monkeypatch.setattr(config, "CPU_NAME", None)
    _jit._use_full_vector_width()
    assert config.CPU_FEATURES is None
