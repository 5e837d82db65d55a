"""``python -m robotapp.cli`` = the ``robotapp`` command (as ``python -m robotapp``)."""

import sys

from robotapp.cli import main

sys.exit(main())
