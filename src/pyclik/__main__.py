"""``python -m pyclik``: the ``pyclik`` command, for an environment whose scripts are not on PATH."""

import sys

from pyclik.cli import main

sys.exit(main())
