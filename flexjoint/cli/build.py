"""``flexjoint build [--params FILE.toml] [--only MODEL...] [--cross-check DIR]``: the FMUs."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from flexjoint.build import FMU_DIR, SPEC_FACTORIES
from flexjoint.cli.options import add_overwrite

__all__ = ["add_parser"]


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``build`` subcommand to the ``flexjoint`` parser's subparsers."""
    build = subparsers.add_parser(
        "build", help="build the FMUs into fmus/",
        description="Build every FMU (or those named by --only), a parameter file's values "
                    "baked in as their start values.")
    build.add_argument("-o", "--output-dir", type=Path, default=FMU_DIR,
                       help="folder for the FMUs (default: fmus)")
    build.add_argument("--params", type=Path, default=None, metavar="FILE.toml",
                       help="parameter file whose values become the FMUs' start values "
                            "(default: none, the models' defaults)")
    build.add_argument("--only", nargs="+", metavar="MODEL", choices=list(SPEC_FACTORIES),
                       help=f"build only these FMUs (of {', '.join(SPEC_FACTORIES)})")
    build.add_argument("--cross-check", type=Path, default=None, metavar="DIR",
                       help="also write the FMI cross-check files of each FMU under DIR")
    add_overwrite(build)
    build.set_defaults(func=_cmd_build)
    return build


def _cmd_build(args: argparse.Namespace) -> int:
    from flexjoint.build import build_fmus
    from flexjoint.progress import Progress

    models = args.only or list(SPEC_FACTORIES)
    if args.cross_check is not None:
        from flexjoint.atomic import check_output_folder
        from flexjoint.interop.cross_check import model_folder

        for model in models:
            check_output_folder(model_folder(args.cross_check, model), args.overwrite)
    with Progress(len(models), "build") as progress:
        paths = build_fmus(args.output_dir, args.params, models,
                           on_built=lambda path: progress.advance(str(path)))
    for path in paths:
        print(f"written: {path}")
    if args.cross_check is not None:
        from flexjoint.interop.cross_check import write_cross_check

        write_cross_check(args.cross_check, dict(zip(models, paths)), overwrite=args.overwrite)
        print(f"written: {args.cross_check}/")
    return 0
