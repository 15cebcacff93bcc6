"""``python -m pam_axis``: the ``pam-axis`` command line."""

import sys

from pam_axis.scenarios.cli.main import main

sys.exit(main())
