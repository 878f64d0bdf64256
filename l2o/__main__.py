"""``python -m l2o`` runs the command line."""

import sys

from l2o.cli import main

sys.exit(main())
