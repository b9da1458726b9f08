"""``python -m orthoglide_ros.cli`` runs the ``orthoglide`` command line."""
import sys

from . import main

sys.exit(main())
