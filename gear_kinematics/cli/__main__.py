"""`python -m gear_kinematics.cli`: the same as the `gear-kinematics` command."""

import sys

from gear_kinematics.cli.main import main

sys.exit(main())
