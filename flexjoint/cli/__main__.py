"""``python -m flexjoint.cli``: the ``flexjoint`` command."""

from flexjoint.cli.main import run

run()
