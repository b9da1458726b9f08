"""``python -m orthoglide_ros.cli`` runs the ``orthoglide`` command line."""
import sys

from orthoglide_ros.cli import main

sys.exit(main())
