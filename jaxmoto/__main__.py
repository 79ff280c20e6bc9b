"""``python -m jaxmoto``: see :mod:`jaxmoto.cli`."""

from .cli import main

raise SystemExit(main())
