"""``python -m sim_server``: the same as ``acs-server``."""

import sys

from sim_server.cli import main

sys.exit(main())
