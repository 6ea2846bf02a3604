"""``precision: auto``: bf16 only where the hardware computes it natively (CPU flags and the
oneDNN ISA cap, or the GPU), fp32 elsewhere; explicit values pass through."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
import yaml

from uavterrain.core import paths
from uavterrain.learn import select_device
from uavterrain.learn.crossval import CrossValConfig, CrossValError
from uavterrain.learn.precision import (
    BF16_MIN_SIZE_PX,
    PrecisionError,
    choose_precision,
    read_cpu_flags,
    resolve_precision,
)

CPU = torch.device("cpu")
#: flags of an AVX2-only CPU (like this project's 2-core dev machine), AVX512-BF16 and AMX ones
AVX2 = "fpu sse sse2 ssse3 sse4_1 sse4_2 avx f16c fma avx2 bmi2"
AVX512_BF16 = f"{AVX2} avx512f avx512dq avx512bw avx512vl avx512_vnni avx512_bf16"
AMX = f"{AVX512_BF16} amx_bf16 amx_tile amx_int8"


def auto(flags: str, environ: dict[str, str], size_px: int | None = None) -> str:
    return resolve_precision("auto", CPU, size_px=size_px, cpu_flags=flags, environ=environ)


def test_avx2_only_cpu_gets_fp32() -> None:
    choice = choose_precision("auto", CPU, cpu_flags=AVX2, environ={})
    assert choice.precision == "fp32"
    assert "no avx512_bf16/amx_bf16" in choice.reason


def test_avx512_bf16_cpu_gets_bf16_without_an_isa_cap() -> None:
    assert auto(AVX512_BF16, {}) == "bf16"
    assert auto(AVX512_BF16, {"ONEDNN_MAX_CPU_ISA": ""}) == "bf16"  # set but empty: no cap


def test_isa_cap_below_bf16_gives_fp32() -> None:
    choice = choose_precision("auto", CPU, cpu_flags=AVX512_BF16,
                              environ={"ONEDNN_MAX_CPU_ISA": "AVX2"})
    assert choice.precision == "fp32"
    assert "ONEDNN_MAX_CPU_ISA=AVX2" in choice.reason
    for cap in ("SSE41", "AVX", "AVX2_VNNI", "AVX2_VNNI_2", "AVX512_CORE", "AVX512_CORE_VNNI"):
        assert auto(AVX512_BF16, {"ONEDNN_MAX_CPU_ISA": cap}) == "fp32", cap


@pytest.mark.parametrize("cap", ["AVX512_CORE_BF16", "AVX512_CORE_AMX", "AVX10_1_512",
                                 "AVX512_CORE_AMX_FP16", "DEFAULT", "ALL", "avx512_core_bf16"])
def test_isa_cap_at_or_above_bf16_keeps_bf16(cap: str) -> None:
    assert auto(AVX512_BF16, {"ONEDNN_MAX_CPU_ISA": cap}) == "bf16"


def test_amx_cpu_with_amx_cap_gets_bf16() -> None:
    amx_only = f"{AVX2} amx_bf16 amx_tile"  # no avx512_bf16: only the AMX path can run bf16
    assert auto(amx_only, {"ONEDNN_MAX_CPU_ISA": "AVX512_CORE_AMX"}) == "bf16"
    assert auto(AMX, {"ONEDNN_MAX_CPU_ISA": "AVX512_CORE_AMX"}) == "bf16"
    # capped below AMX, the AMX tiles are off limits and nothing else computes bf16
    assert auto(amx_only, {"ONEDNN_MAX_CPU_ISA": "AVX512_CORE_BF16"}) == "fp32"


def test_legacy_dnnl_cap_is_read_and_onednn_takes_precedence() -> None:
    assert auto(AVX512_BF16, {"DNNL_MAX_CPU_ISA": "AVX2"}) == "fp32"
    assert auto(AVX512_BF16, {"ONEDNN_MAX_CPU_ISA": "ALL", "DNNL_MAX_CPU_ISA": "AVX2"}) == "bf16"


def test_unknown_isa_cap_falls_back_to_fp32() -> None:
    choice = choose_precision("auto", CPU, cpu_flags=AVX512_BF16,
                              environ={"ONEDNN_MAX_CPU_ISA": "AVX512_TYPO"})
    assert choice.precision == "fp32"
    assert "not a oneDNN ISA" in choice.reason


@pytest.mark.parametrize("flags", [AVX2, AMX])
def test_explicit_values_pass_through(flags: str) -> None:
    for requested in ("fp32", "bf16"):
        choice = choose_precision(requested, CPU, size_px=64, cpu_flags=flags, environ={})
        assert (choice.precision, choice.reason) == (requested, "set explicitly")


@pytest.mark.parametrize("requested", ["fp16", "BF16", "", "float32"])
def test_unknown_precision_refused(requested: str) -> None:
    with pytest.raises(PrecisionError, match=r"precision must be one of \('auto', 'fp32', "
                                             r"'bf16'\), got"):
        resolve_precision(requested, CPU, cpu_flags=AMX, environ={})


def test_crossval_config_accepts_auto_and_refuses_unknown_values() -> None:
    section = dict(yaml.safe_load(paths.project_path("params.yaml").read_text())["train"]
                   ["crossval"])
    assert section["precision"] == "auto"  # the default
    assert CrossValConfig.from_params(section).precision == "auto"
    with pytest.raises(CrossValError, match="train.precision must be one of"):
        CrossValConfig.from_params({**section, "precision": "fp16"})


def test_small_patches_get_fp32_under_auto_and_refuse_explicit_bf16() -> None:
    small = BF16_MIN_SIZE_PX - 1
    choice = choose_precision("auto", CPU, size_px=small, cpu_flags=AMX, environ={})
    assert choice.precision == "fp32"
    assert f"{small} px" in choice.reason
    assert auto(AMX, {}, size_px=BF16_MIN_SIZE_PX) == "bf16"
    with pytest.raises(PrecisionError, match=f"bf16 needs patches of at least "
                                             f"{BF16_MIN_SIZE_PX} px, got {small}"):
        resolve_precision("bf16", CPU, size_px=small, cpu_flags=AMX, environ={})


def test_cpu_flags_read_from_cpuinfo(tmp_path: Path) -> None:
    cpuinfo = tmp_path / "cpuinfo"
    cpuinfo.write_text("processor\t: 0\nmodel name\t: avx512_bf16 in a name is no flag\n"
                       f"flags\t\t: {AVX512_BF16}\n\nprocessor\t: 1\nflags\t\t: {AVX512_BF16}\n")
    flags = read_cpu_flags(cpuinfo)
    assert "avx512_bf16" in flags.split()
    assert "name" not in flags.split()
    assert auto(read_cpu_flags(tmp_path / "absent"), {}) == "fp32"
    cpuinfo.write_text(f"model name\t: avx512_bf16\nflags\t\t: {AVX2}\n")
    assert auto(read_cpu_flags(cpuinfo), {}) == "fp32"


@pytest.fixture
def fake_cuda(monkeypatch: pytest.MonkeyPatch):
    """A CUDA machine as far as device selection and the bf16 query go; returns the kwargs of
    each ``is_bf16_supported`` call, its answer set through ``calls.native``."""

    class Calls(list):
        native = True

    calls = Calls()

    def is_bf16_supported(**kwargs) -> bool:
        calls.append(kwargs)
        return calls.native

    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "is_bf16_supported", is_bf16_supported)
    return calls


def test_cuda_is_selected_and_auto_gives_bf16_there(fake_cuda) -> None:
    device = select_device()
    assert device.type == "cuda"
    choice = choose_precision("auto", device, size_px=256, cpu_flags=AVX2, environ={})
    assert choice.precision == "bf16"  # the AVX2-only host CPU does not matter on the GPU
    # emulated bf16 (pre-Ampere GPUs) must not count as native
    assert fake_cuda == [{"including_emulation": False}]


def test_cuda_without_native_bf16_gets_fp32(fake_cuda) -> None:
    fake_cuda.native = False
    choice = choose_precision("auto", select_device(), size_px=256)
    assert choice.precision == "fp32"
    assert "no native bf16" in choice.reason


def test_other_devices_get_fp32() -> None:
    assert resolve_precision("auto", torch.device("meta"), cpu_flags=AMX, environ={}) == "fp32"
