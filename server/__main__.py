"""``python -m server``: the same as the ``pavlov`` command."""

import sys

from server.cli import main

sys.exit(main())
