"""``python -m trav_nav.cli``: the ``trav_nav`` command (what torchrun and make call)."""

import sys

from . import main

sys.exit(main())
