"""``python -m smc_pin``: the ``smc-pin`` command."""

import sys

from smc_pin.apps.cli import console

sys.exit(console())
