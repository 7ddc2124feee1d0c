"""``python -m mares_ea``: the same command line as ``mares-ea``."""

from .cli import main

raise SystemExit(main())
