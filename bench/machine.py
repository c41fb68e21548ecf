"""The machine a benchmark ran on: every benchmark prints it beside its figures."""

from __future__ import annotations

import platform
from pathlib import Path


def _widest_vectors(flags: set[str]) -> str:
    """Return the widest SIMD the convolutions can use: what sets their speed most between CPUs."""
    if "avx512f" in flags:
        return "AVX-512" + (" VNNI" if "avx512_vnni" in flags else "")
    if "avx2" in flags:
        return "AVX2"
    return "no AVX2"


def cpu_name() -> str:
    """Return the CPU model from ``/proc/cpuinfo`` with its family and vector width.

    Two CPUs of one model name can differ by a factor in the network's time ("AMD EPYC" is
    several generations), so the family, model and widest SIMD are part of the name.
    Elsewhere, what ``platform`` knows.
    """
    try:
        fields: dict[str, str] = {}
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if not line.strip():
                break  # the first processor's block is enough
            key, _, value = line.partition(":")
            fields[key.strip()] = value.strip()
    except OSError:
        fields = {}
    if "model name" not in fields:
        return platform.processor() or "unknown CPU"
    vectors = _widest_vectors(set(fields.get("flags", "").split()))
    family, model = fields.get("cpu family", "?"), fields.get("model", "?")
    return f"{fields['model name']} (family {family}, model {model}, {vectors})"


def default_network_arithmetic() -> str:
    """Return what the default ``network_precision: auto`` runs the network in on this CPU.

    The default rows of a benchmark are bfloat16 on a CPU with bfloat16 instructions and
    float32 elsewhere, so every benchmark says which.
    """
    from sganvo_ros.vo.network_precision import resolved_precision

    return f"the default's network in {resolved_precision('auto', 'cpu')}"
