"""What the CPU does natively, where it changes which code path is fast (or works at all).

bf16 matmuls are native on x86 only with AVX512-BF16 or AMX (e.g. Intel Sapphire Rapids); elsewhere (AVX2 hosts
such as AMD EPYC Milan, one of the machines this project runs on) torch emulates them, ~20x slower than fp32
for the agents' critic update, and oneDNN's fused bf16 linear cannot be built at all. The hosts behind
"the same" 2-core machine differ between sessions, so this is checked at run time, not assumed.
"""

from __future__ import annotations

import platform
import warnings
from pathlib import Path

import torch


def cpu_has_native_bf16() -> bool:
    """Whether oneDNN runs bf16 matmuls natively on this CPU."""
    try:
        return bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except (AttributeError, RuntimeError):
        return False


def check_torch_device(device) -> torch.device:
    """`device` as a torch.device this torch can use, else ValueError naming it: a malformed name, or CUDA on a CPU
    build or a machine without a GPU (which torch reports as an AssertionError deep in the first tensor op)."""
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError) as err:
        raise ValueError(f"device must be a torch device such as 'cpu' or 'cuda', got {device!r}") from err
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"device {device!r}: this torch sees no CUDA device (a CPU build, or no GPU); "
                         "use --device cpu")
    return dev


def warn_if_bf16_emulated(device: str | torch.device, what: str) -> None:
    """A RuntimeWarning when `what` is about to run bf16 matmuls that this CPU only emulates."""
    if torch.device(device).type == "cpu" and not cpu_has_native_bf16():
        isa = torch.backends.cpu.get_cpu_capability()
        warnings.warn(f"{what}: bf16 on a CPU without native bf16 matmuls ({isa}) is emulated, far slower "
                      "than float32 (~20x for the SAC update on an AVX2 host); use float32 here", RuntimeWarning,
                      stacklevel=3)


def cpu_description() -> dict[str, str]:
    """{"cpu": model name, "isa": torch's CPU capability (AVX2, AVX512, ...)}: recorded with results whose bits
    depend on the CPU (dataset checksums)."""
    name = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                name = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": name, "isa": torch.backends.cpu.get_cpu_capability()}
