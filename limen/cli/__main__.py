"""``python -m limen.cli``: the same as the ``limen`` command."""

import sys

from limen.cli import main

sys.exit(main())
