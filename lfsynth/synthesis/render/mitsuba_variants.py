"""Mitsuba's variant: which one lfsynth renders with, and plugins installed once per variant.

Variant: ``llvm_ad_rgb`` with ``DRJIT_LIBLLVM_PATH`` pointed at libLLVM 19 when present (older
Debian LLVMs crash Dr.Jit 1.5), else ``scalar_rgb`` with a warning; ``cuda_ad_rgb`` on a GPU.
lfsynth's own Mitsuba plugins (:mod:`~lfsynth.synthesis.render.mitsuba_glossy`,
:mod:`~lfsynth.synthesis.render.mitsuba_mirror`, :mod:`~lfsynth.synthesis.render.mitsuba_guides`)
derive from the current variant's classes, so each is installed once per variant
(:func:`once_per_variant`). Mitsuba itself is imported only when a function here runs.
"""

from __future__ import annotations

import functools
import os
import warnings
from collections.abc import Callable

from lfsynth.core import quiet, signals

LIBLLVM19 = "/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1"
PREFERRED_VARIANT = "llvm_ad_rgb"
FALLBACK_VARIANT = "scalar_rgb"
#: The variant of ``--device gpu`` (and of ``auto`` where Dr.Jit's CUDA backend starts).
GPU_VARIANT = "cuda_ad_rgb"


def once_per_variant(install: Callable[[], None]) -> Callable[[], None]:
    """Decorator for the functions that install lfsynth's own Mitsuba plugins (their classes
    derive from the current variant's ``mi.BSDF`` or ``mi.SamplingIntegrator``): run once per
    variant."""
    done: set[str] = set()

    @functools.wraps(install)
    def wrapper() -> None:
        import mitsuba as mi

        if mi.variant() not in done:
            install()
            done.add(mi.variant())

    return wrapper


def select_variant(variant: str | None = None) -> str:
    """Import Mitsuba and set its variant (``None``: llvm_ad_rgb if it works, else scalar_rgb);
    returns it."""
    if (
        variant in (None, PREFERRED_VARIANT)
        and "DRJIT_LIBLLVM_PATH" not in os.environ
        and os.path.exists(LIBLLVM19)
    ):
        os.environ["DRJIT_LIBLLVM_PATH"] = LIBLLVM19
    with quiet.native_chatter():  # Dr.Jit reports a missing libLLVM on import
        import drjit as dr
        import mitsuba as mi

    if not quiet.VERBOSE:  # Dr.Jit's own warnings stay off the terminal (--verbose shows them)
        dr.set_log_level(dr.LogLevel.Error)
    if variant is not None:
        mi.set_variant(variant)
        return variant
    try:
        with quiet.native_chatter():
            mi.set_variant(PREFERRED_VARIANT)
            dr.eval(mi.Float(1.0) + 1.0)  # fails here when the LLVM backend cannot start
        return PREFERRED_VARIANT
    except Exception as exc:  # noqa: BLE001 - any failure of the LLVM backend means: fall back
        signals.raise_if_stopped()  # unless it failed because the command was stopped
        warnings.warn(
            f"Mitsuba {PREFERRED_VARIANT} unavailable ({exc}); rendering with "
            f"{FALLBACK_VARIANT}, about 2x slower"
        )
        mi.set_variant(FALLBACK_VARIANT)
        return FALLBACK_VARIANT
