"""Selects the Mitsuba variant once per process, after finding a libLLVM the LLVM backend can use.

Dr.Jit's LLVM backend needs libLLVM >= 16: Debian 12's LLVM 15 crashes the process on the first
float min/max (``LLVM ERROR: Cannot select ... fminimum``) and LLVM 14 is refused as too old. So we
pick the newest libLLVM >= 16 ourselves (honouring ``DRJIT_LIBLLVM_PATH``) before drjit loads.
"""

from __future__ import annotations

import glob
import importlib.metadata
import os
import re

from radiance.errors import InputError

MIN_LLVM = 16
LLVM_DIRS = ("/usr/lib/x86_64-linux-gnu", "/usr/lib/aarch64-linux-gnu", "/usr/lib", "/usr/local/lib",
             "/usr/lib/llvm-*/lib", "/opt/homebrew/opt/llvm/lib", "/usr/local/opt/llvm/lib")
VARIANTS = {"cpu": "llvm_ad_rgb", "cuda": "cuda_ad_rgb"}
INSTALL_HINT = "install one with: sudo apt-get install -y libllvm19"


def llvm_major(path: str) -> int | None:
    """Major version from a libLLVM file name (libLLVM-19.so, libLLVM.so.19.1, libLLVM-17.dylib)."""
    m = re.search(r"libLLVM[-.](?:so\.)?(\d+)", os.path.basename(path))
    return int(m.group(1)) if m else None


def find_libllvm() -> str:
    """Path of the libLLVM to use: DRJIT_LIBLLVM_PATH if set, else the newest >= 16 on the system.

    Raises InputError (one line, with the fix) when none is usable.
    """
    forced = os.environ.get("DRJIT_LIBLLVM_PATH")
    if forced:
        if not os.path.isfile(forced):
            raise InputError(f"DRJIT_LIBLLVM_PATH={forced} does not exist; unset it or {INSTALL_HINT}")
        return forced
    found = {}
    for d in LLVM_DIRS:
        for path in glob.glob(os.path.join(d, "libLLVM*.so*")) + glob.glob(os.path.join(d, "libLLVM*.dylib")):
            major = llvm_major(path)
            if major is not None and os.path.isfile(path):
                found.setdefault(major, path)
    usable = [m for m in found if m >= MIN_LLVM]
    if not usable:
        have = ", ".join(f"LLVM {m}" for m in sorted(found)) or "none"
        raise InputError(f"Dr.Jit needs libLLVM >= {MIN_LLVM} for the CPU backend (found: {have}); {INSTALL_HINT}")
    return found[max(usable)]


def use_variant(device: str = "cpu") -> str:
    """Select the Mitsuba variant for ``device`` ('cpu' or 'cuda') and return its name.

    Safe to call again with the same device; a different device later in the same process is refused,
    since Dr.Jit arrays of one backend cannot be mixed with the other's.
    """
    if device not in VARIANTS:
        raise InputError(f"unknown device {device!r}; use one of: {', '.join(VARIANTS)}")
    variant = VARIANTS[device]
    if device == "cpu":
        os.environ["DRJIT_LIBLLVM_PATH"] = find_libllvm()
    import mitsuba as mi

    current = mi.variant()
    if current == variant:
        return variant
    if current is not None:
        raise InputError(f"Mitsuba variant {current} is already active; cannot switch to {variant} in one process")
    try:
        mi.set_variant(variant)
    except (ImportError, AttributeError, RuntimeError) as exc:
        hint = "no CUDA GPU/driver found; drop --device cuda" if device == "cuda" else INSTALL_HINT
        raise InputError(f"cannot start Mitsuba variant {variant} ({exc}); {hint}") from None
    import drjit as dr

    backend = dr.JitBackend.CUDA if device == "cuda" else dr.JitBackend.LLVM
    if not dr.has_backend(backend):
        hint = "no CUDA GPU/driver found; drop --device cuda" if device == "cuda" else INSTALL_HINT
        raise InputError(f"Dr.Jit backend for {variant} is not available; {hint}")
    return variant


def describe() -> dict:
    """Versions and settings of the active backend, for ``radiance info``."""
    import drjit as dr
    import mitsuba as mi

    try:  # read the version without importing pycolmap (importing it before Pillow breaks PNG writes)
        colmap_version = importlib.metadata.version("pycolmap")
    except importlib.metadata.PackageNotFoundError:
        colmap_version = "not installed"
    info = {"variant": mi.variant(), "mitsuba": mi.__version__, "drjit": dr.__version__,
            "pycolmap": colmap_version, "threads": dr.thread_count()}
    if mi.variant().startswith("llvm"):
        info["libllvm"] = os.environ.get("DRJIT_LIBLLVM_PATH", "")
        info["llvm_version"] = ".".join(map(str, dr.detail.llvm_version()))
    else:
        info["cuda_version"] = ".".join(map(str, dr.detail.cuda_version()))
    return info
