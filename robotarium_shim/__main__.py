"""``python -m robotarium_shim SCRIPT.py ...``: the runner (:mod:`robotarium_shim._sim.runner`)."""

import sys

from robotarium_shim._sim.runner import main

if __name__ == "__main__":
    sys.exit(main())
