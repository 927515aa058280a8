"""``python -m uav_attitude_env.cli``."""

import sys

from uav_attitude_env.cli import main

sys.exit(main())
