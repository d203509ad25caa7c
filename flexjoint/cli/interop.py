"""``flexjoint export-ssp SCENARIO [--run NAME] [-o system.ssp]``: a scenario run as an SSP archive.

Parses the arguments and calls :func:`flexjoint.interop.ssp.export_scenario`.  A run's step
events go beside the archive as a libcosim scenario file (``<archive>.events.json``).  A run
with something SSP 1.0 cannot express (a noise source) is refused with exit status 2 and a
message naming the file, the run and what cannot be exported; nothing is written.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from flexjoint.cli.options import add_fmu_dir

__all__ = ["add_parser"]


def add_parser(subparsers: Any) -> None:
    """Add the interoperability subcommands (``export-ssp``) to the ``flexjoint`` parser.

    Parameters
    ----------
    subparsers : argparse subparsers action
        What ``ArgumentParser.add_subparsers`` returned.
    """
    ssp = subparsers.add_parser(
        "export-ssp", help="write a scenario run as an SSP 1.0 archive (libcosim runs it)",
        description="Write one run of a scenario as an SSP 1.0 archive: SystemStructure.ssd "
                    "(components, connectors, connections, parameter values, the fixed step "
                    "as the OSP annotation) and the FMUs under resources/; the run's step "
                    "events, if any, beside it as a libcosim scenario file "
                    "(FILE.events.json, for CosimExecution.load_scenario).")
    ssp.add_argument("scenario", type=Path, metavar="SCENARIO", help="scenario file (TOML)")
    ssp.add_argument("--run", default=None, metavar="NAME",
                     help="the run to export (needed when the scenario has several)")
    ssp.add_argument("-o", "--output", type=Path, default=None, metavar="FILE.ssp",
                     help="the archive (default: <scenario name>_<run>.ssp)")
    add_fmu_dir(ssp)
    ssp.set_defaults(func=_cmd_export_ssp)


def _cmd_export_ssp(args: argparse.Namespace) -> int:
    from flexjoint.interop.ssp import events_path, export_scenario

    archive = export_scenario(args.scenario, args.run, args.output, args.fmu_dir)
    print(f"written: {archive}")
    events = events_path(archive)
    if events.exists() and events.stat().st_mtime_ns >= archive.stat().st_mtime_ns:
        print(f"written: {events} (the run's step events, a libcosim scenario file)")
    return 0
