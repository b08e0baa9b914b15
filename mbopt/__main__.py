"""``python -m mbopt``."""

from mbopt.cli import main

main()
