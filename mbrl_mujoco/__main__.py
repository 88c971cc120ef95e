import sys

from mbrl_mujoco.cli import main

sys.exit(main())
