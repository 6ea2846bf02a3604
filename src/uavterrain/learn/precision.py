"""Which training precision to run: ``auto`` picks bf16 mixed precision only where the hardware
computes it natively, fp32 elsewhere.

bf16 autocast is what recent GPUs and CPUs with AVX512-BF16 or AMX run fastest, but on an
AVX2-only CPU oneDNN emulates the bf16 convolutions and ResNet18 trains 3-6x *slower* than in fp32
(64 px, batch 32, 2 cores: ``benchmarks/bench_precision.py``).
``torch.backends.cpu.get_cpu_capability()`` only names the vector width (``AVX2``, ``AVX512``),
never bf16, so the CPU rule reads the kernel's CPU flags and the oneDNN ISA cap
(``ONEDNN_MAX_CPU_ISA``, oneDNN's "CPU Dispatcher Control") instead.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import torch

from uavterrain.learn.training import PRECISIONS, TrainingError

#: the values ``train.crossval.precision`` accepts; ``auto`` resolves to one of PRECISIONS
REQUESTED_PRECISIONS = ("auto", *PRECISIONS)
#: below this patch size ResNet18 ends in 1 x 1 feature maps, whose batch-norm statistics in bf16
#: turned NaN in 2–3 of 30 short trainings (none of 30 at 64 px)
BF16_MIN_SIZE_PX = 64
#: /proc/cpuinfo flags of native bf16 arithmetic: AVX512-BF16 dot products, AMX bf16 tiles
CPU_BF16_FLAGS = ("avx512_bf16", "amx_bf16")
#: oneDNN's ISA cap names, each with the native bf16 paths it still allows (the aliases and the
#: partial order of oneDNN's dispatcher-control guide; AVX2_VNNI_2's bf16 is conversion only)
ONEDNN_ISA_BF16: dict[str, frozenset[str]] = {
    **{name: frozenset() for name in ("SSE41", "AVX", "AVX2", "AVX2_VNNI", "AVX2_VNNI_2",
                                      "AVX512_CORE", "AVX512_CORE_VNNI")},
    **{name: frozenset({"avx512_bf16"}) for name in ("AVX512_CORE_BF16", "AVX512_CORE_FP16",
                                                     "AVX10_1_512", "AVX10_2_512")},
    **{name: frozenset(CPU_BF16_FLAGS) for name in (
        "AVX512_CORE_AMX", "AVX10_1_512_AMX", "AVX512_CORE_AMX_FP16", "AVX10_1_512_AMX_FP16",
        "AVX10_2_512_AMX_2", "DEFAULT", "ALL")},
}
#: oneDNN reads the legacy DNNL_ name when the ONEDNN_ one is unset
ISA_VARIABLES = ("ONEDNN_MAX_CPU_ISA", "DNNL_MAX_CPU_ISA")


class PrecisionError(TrainingError):
    """An unknown precision, or bf16 asked for where it is known to fail."""


@dataclass(frozen=True)
class PrecisionChoice:
    """A resolved precision (``fp32`` or ``bf16``), what was asked for and why it was chosen."""

    precision: str
    requested: str
    reason: str

    def describe(self) -> str:
        """One line for logs, e.g. ``precision fp32 (auto: no avx512_bf16/amx_bf16 ...)``."""
        return f"precision {self.precision} ({self.requested}: {self.reason})"


def read_cpu_flags(path: str | Path = "/proc/cpuinfo") -> str:
    """The ``flags`` lines of ``path`` ("" where there is none, e.g. not Linux or not x86)."""
    try:
        text = Path(path).read_text(encoding="utf-8", errors="replace")
    except OSError:
        return ""
    return "\n".join(line.split(":", 1)[-1] for line in text.splitlines()
                     if line.startswith("flags"))


def onednn_isa_cap(environ: Mapping[str, str]) -> tuple[str, str] | None:
    """The variable and value (upper case) of the oneDNN ISA cap set in ``environ``, or None
    when there is none."""
    for name in ISA_VARIABLES:
        value = environ.get(name, "").strip()
        if value:
            return name, value.upper()
    return None


def cpu_bf16_reason(cpu_flags: str, environ: Mapping[str, str]) -> tuple[bool, str]:
    """Whether oneDNN runs bf16 natively on this CPU (its ``cpu_flags``, whitespace-separated,
    and the ISA cap in ``environ``), and why in a few words."""
    flags = set(cpu_flags.split())
    present = [flag for flag in CPU_BF16_FLAGS if flag in flags]
    if not present:
        return False, f"the CPU has no {'/'.join(CPU_BF16_FLAGS)}, bf16 would be emulated"
    cap = onednn_isa_cap(environ)
    if cap is None:
        return True, f"the CPU has {'/'.join(present)}"
    setting = "=".join(cap)
    if cap[1] not in ONEDNN_ISA_BF16:
        # a name this table does not know may be newer or a typo: fp32 is never the slow one
        return False, f"{setting} is not a oneDNN ISA known here"
    allowed = [flag for flag in present if flag in ONEDNN_ISA_BF16[cap[1]]]
    if not allowed:
        return False, f"the CPU has {'/'.join(present)} but {setting} keeps oneDNN from it"
    return True, f"the CPU has {'/'.join(allowed)}, allowed by {setting}"


def _cuda_bf16(device: torch.device) -> bool:
    # without emulation: pre-Ampere GPUs "support" bf16 only by running it slowly in fp32
    if device.index is None:
        return bool(torch.cuda.is_bf16_supported(including_emulation=False))
    with torch.cuda.device(device):
        return bool(torch.cuda.is_bf16_supported(including_emulation=False))


def choose_precision(requested: str, device: torch.device | str, *, size_px: int | None = None,
                     cpu_flags: str | None = None,
                     environ: Mapping[str, str] | None = None) -> PrecisionChoice:
    """Resolve ``requested`` (``auto``, ``fp32`` or ``bf16``) on ``device`` for patches of
    ``size_px`` px (None: not checked) into ``fp32`` or ``bf16``, with the reason.

    Explicit values pass through, except bf16 below :data:`BF16_MIN_SIZE_PX`, which is refused.
    ``auto``: fp32 below that size; on CUDA bf16 when the GPU has native bf16; on the CPU bf16
    when ``cpu_flags`` (default: /proc/cpuinfo) show AVX512-BF16 or AMX and ``environ`` (default:
    ``os.environ``) sets no ``ONEDNN_MAX_CPU_ISA`` below them; fp32 otherwise.
    """
    if requested not in REQUESTED_PRECISIONS:
        raise PrecisionError(f"precision must be one of {REQUESTED_PRECISIONS}, got {requested!r}")
    device = torch.device(device)
    small = size_px is not None and size_px < BF16_MIN_SIZE_PX
    if requested == "bf16" and small:
        raise PrecisionError(f"bf16 needs patches of at least {BF16_MIN_SIZE_PX} px, got "
                             f"{size_px}: below, ResNet18's last feature maps are 1 x 1 and their "
                             "bf16 batch-norm statistics turn NaN now and then; use fp32 or auto")
    if requested != "auto":
        return PrecisionChoice(requested, requested, "set explicitly")
    if small:
        return PrecisionChoice("fp32", requested, f"{size_px} px patches are below the "
                               f"{BF16_MIN_SIZE_PX} px bf16 needs")
    if device.type == "cuda":
        if _cuda_bf16(device):
            return PrecisionChoice("bf16", requested, "the GPU computes bf16 natively")
        return PrecisionChoice("fp32", requested, "the GPU has no native bf16")
    if device.type == "cpu":
        native, reason = cpu_bf16_reason(read_cpu_flags() if cpu_flags is None else cpu_flags,
                                         os.environ if environ is None else environ)
        return PrecisionChoice("bf16" if native else "fp32", requested, reason)
    return PrecisionChoice("fp32", requested, f"no bf16 rule for {device.type} devices")


def resolve_precision(requested: str, device: torch.device | str, *, size_px: int | None = None,
                      cpu_flags: str | None = None,
                      environ: Mapping[str, str] | None = None) -> str:
    """``fp32`` or ``bf16``: :func:`choose_precision` without the reason.

    >>> resolve_precision("auto", "cpu", cpu_flags="fpu sse2 avx2 fma", environ={})
    'fp32'
    >>> resolve_precision("auto", "cpu", cpu_flags="avx2 avx512f avx512_bf16", environ={})
    'bf16'
    """
    return choose_precision(requested, device, size_px=size_px, cpu_flags=cpu_flags,
                            environ=environ).precision


__all__ = [
    "BF16_MIN_SIZE_PX",
    "CPU_BF16_FLAGS",
    "ISA_VARIABLES",
    "ONEDNN_ISA_BF16",
    "REQUESTED_PRECISIONS",
    "PrecisionChoice",
    "PrecisionError",
    "choose_precision",
    "cpu_bf16_reason",
    "onednn_isa_cap",
    "read_cpu_flags",
    "resolve_precision",
]
