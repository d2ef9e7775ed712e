"""``python -m blade_cam`` runs the command line."""

import sys

from blade_cam.cli.main import main

sys.exit(main())
