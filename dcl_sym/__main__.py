"""``python -m dcl_sym``: the ``dcl-sym`` command."""

import sys

from .cli import main

sys.exit(main())
