"""``python -m pyclik``: the ``pyclik`` command, where its script is not on PATH."""

import sys

from pyclik.cli import main

sys.exit(main())
