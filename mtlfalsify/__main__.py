"""``python -m mtlfalsify``: the same as the ``mtlfalsify`` command."""

from mtlfalsify.cli import main

raise SystemExit(main())
