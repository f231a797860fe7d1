"""Which processor renders: ``--device auto|cpu|gpu``.

``auto`` takes a GPU when the backend finds one and the CPU otherwise; ``gpu`` insists (one line,
exit 2, when there is none); ``cpu`` never looks. Mitsuba renders on a GPU with its
``cuda_ad_rgb`` variant (Dr.Jit's CUDA backend must start: an NVIDIA driver); Cycles with OptiX,
else CUDA, when its preferences list such a device.
"""

from __future__ import annotations

from enum import StrEnum

from lfsynth.core import quiet
from lfsynth.core.errors import InputError
from lfsynth.synthesis.render.stdout import silenced_stdout


class Device(StrEnum):
    """A requested device (``--device``); :func:`resolve_device` turns ``auto`` into another."""

    AUTO = "auto"
    CPU = "cpu"
    GPU = "gpu"


#: The values of ``--device`` (and ``RenderSettings.device``), in the order the CLI lists them.
DEVICES = tuple(Device)


def mitsuba_has_gpu() -> bool:
    """True when Dr.Jit's CUDA backend can start (an NVIDIA GPU and driver)."""
    with quiet.native_chatter():  # Dr.Jit reports a missing libcuda on import
        import drjit as dr

        return bool(dr.has_backend(dr.JitBackend.CUDA))


def cycles_gpu_type() -> str | None:
    """``OPTIX`` or ``CUDA`` when Cycles sees a GPU of that kind (its devices are enabled), else
    None."""
    import bpy

    prefs = bpy.context.preferences.addons["cycles"].preferences
    with quiet.native_chatter(), silenced_stdout():  # Cycles reports every GPU library it lacks
        for kind in ("OPTIX", "CUDA"):
            try:
                prefs.compute_device_type = kind
            except TypeError:  # this build has no such backend
                continue
            prefs.get_devices()
            if any(d.type == kind for d in prefs.devices):
                for d in prefs.devices:
                    d.use = d.type == kind
                return kind
        prefs.compute_device_type = "NONE"
    return None


def check_device(device: str, flag: str = "--device") -> None:
    """InputError naming ``flag`` unless ``device`` is one of :data:`DEVICES`."""
    if device not in DEVICES:
        raise InputError(flag, f"{device!r}: expected one of {', '.join(DEVICES)}")


#: Per backend: whether it has a GPU to render on, and what to say when it has none.
GPU_PROBES = {
    "mitsuba": (mitsuba_has_gpu, "Dr.Jit's CUDA backend does not start (no NVIDIA GPU or driver)"),
    "blender": (lambda: cycles_gpu_type() is not None, "Cycles finds no OptiX or CUDA device"),
}


def resolve_device(device: str, backend: str) -> Device:
    """``cpu`` or ``gpu`` for a requested ``device`` and a backend; InputError for ``gpu``
    without one."""
    check_device(device)
    if device == Device.CPU:
        return Device.CPU
    has_gpu, what = GPU_PROBES[backend]
    found = has_gpu()
    if device == Device.GPU and not found:
        raise InputError("--device", f"gpu: no GPU to render on: {what}; use --device cpu or auto")
    return Device.GPU if found else Device.CPU


#: Deprecated alias (lfsynth 0.1): :func:`resolve_device`.
resolve = resolve_device
