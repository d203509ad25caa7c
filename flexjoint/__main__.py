"""``python -m flexjoint``: the ``flexjoint`` command."""

from flexjoint.cli.main import run

run()
