"""``python -m hgdctl``: the command line."""

import sys

from hgdctl.app.cli import main

sys.exit(main())
