"""``python -m formation_env`` is the ``formation-env`` command."""

import sys

from .cli import main

sys.exit(main())
