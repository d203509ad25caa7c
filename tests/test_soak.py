"""Lifecycle soak: repeated instantiate-initialize-step-terminate-free leaks nothing much.

``benchmarks/soak.py`` runs 1,000 cycles per FMU against the target of less than 5 MB of
resident memory growth; this test runs 150 with a looser bound (3 MB, four times the
target's share) and asserts that no file descriptor or temporary file is left behind.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from soak import soak

from flexjoint.build import SPEC_FACTORIES

CYCLES = 150
MAX_GROWTH_MB = 3.0


@pytest.mark.slow
@pytest.mark.parametrize("model", list(SPEC_FACTORIES))
def test_lifecycle_soak_leaks_nothing(fmu_dir: Path, model: str,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    result = soak(fmu_dir / f"{model}.fmu", CYCLES)
    with capsys.disabled():
        print(f"\n{model}: {CYCLES} cycles, RSS growth {result.rss_growth_mb:+.2f} MB, "
              f"fd leak {result.fd_leak:+d}, leftovers {result.leftovers}")
    assert result.rss_growth_mb < MAX_GROWTH_MB
    assert result.fd_leak == 0
    assert result.leftovers == []
