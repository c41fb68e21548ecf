"""``bench/machine.py`` names the CPU closely enough to tell two of one model name apart."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
import machine  # noqa: E402


def test_the_widest_vectors_are_named():
    assert machine._widest_vectors({"avx2", "avx512f", "avx512_vnni"}) == "AVX-512 VNNI"
    assert machine._widest_vectors({"avx2", "avx512f"}) == "AVX-512"
    assert machine._widest_vectors({"sse2", "avx2"}) == "AVX2"
    assert machine._widest_vectors({"sse2"}) == "no AVX2"


def test_the_name_carries_the_family_and_vectors_where_cpuinfo_exists():
    name = machine.cpu_name()
    assert name
    if Path("/proc/cpuinfo").exists() and "model name" in Path("/proc/cpuinfo").read_text():
        assert "family" in name and ("AVX" in name)
