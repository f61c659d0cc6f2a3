"""``python -m teachrepeat``: the same command as the installed ``teachrepeat`` (for a checkout without the script)."""

from teachrepeat.cli import main

main()
