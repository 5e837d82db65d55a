"""``python -m robotapp`` = the ``robotapp`` command."""

import sys

from robotapp.cli import main

sys.exit(main())
