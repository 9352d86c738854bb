"""``python -m groundstation`` is the ``groundstation`` command."""

from groundstation.cli import main

main()
