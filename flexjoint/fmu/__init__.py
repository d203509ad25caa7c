"""What runs inside an FMU: the FMI shell and the model cores, exactly the files the build bundles.

=============================  ==========================================================
``flexjoint.fmu.shell``        the pythonfmu slave framework shared by every FMU
``flexjoint.fmu.plant``        eqs. (1)-(10): the plant core (repository folder ``plant_src/``)
``flexjoint.fmu.controller``   Table 1 and eqs. (15)-(22): fuzzy engine and PID
                               (repository folder ``controller_src/``)
``flexjoint.fmu.loop``         the closed loop of both cores, and the loop FMU's slave
``flexjoint.fmu.encoder``      an incremental encoder read as a speed sensor (counts, count
                               differences, a moving mean), and the encoder FMU's slave
=============================  ==========================================================

The cores import each other relatively (``..plant``) and import nothing of ``flexjoint``
outside this package, so that ``flexjoint build`` can copy the package, unchanged, into each
FMU under a name of its own.  A wheel and an editable install place ``plant_src/`` and
``controller_src/`` at ``flexjoint/fmu/plant`` and ``flexjoint/fmu/controller``; in a
checkout that is not installed, :func:`_map_checkout_folders` does the same mapping.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

CORE_FOLDERS = {"plant": "plant_src", "controller": "controller_src"}
"""Subpackage of ``flexjoint.fmu`` -> its folder at the repository root."""


def _map_checkout_folders() -> None:
    """Import ``plant_src/`` and ``controller_src/`` as subpackages when run from a checkout."""
    here = Path(__file__).resolve().parent
    checkout = here.parents[1]
    for name, folder in CORE_FOLDERS.items():
        full_name = f"{__name__}.{name}"
        source = checkout / folder
        if full_name in sys.modules or (here / name).is_dir() or not source.is_dir():
            continue
        if importlib.util.find_spec(full_name) is not None:  # an editable install maps it
            continue
        spec = importlib.util.spec_from_file_location(
            full_name, source / "__init__.py", submodule_search_locations=[str(source)])
        module = importlib.util.module_from_spec(spec)
        sys.modules[full_name] = module
        spec.loader.exec_module(module)


_map_checkout_folders()
