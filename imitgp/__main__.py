"""``python -m imitgp``: the same as the ``imitgp`` command."""

from imitgp.cli.main import main

main()
