"""``python -m uav_attitude_env.cli``."""

import sys

from uav_attitude_env.cli import main

if __name__ == "__main__":  # importing it (API docs) runs nothing
    sys.exit(main())
