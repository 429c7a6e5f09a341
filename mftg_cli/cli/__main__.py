"""``python -m mftg_cli.cli``: the console script."""

from . import main

main()
