"""``python -m mrgs``."""

import gc
import sys

from mrgs.cli.main import main

code = main()
# The process ends here: keep the interpreter's final garbage collection from walking a
# large heap (maps, compiled kernels) object by object, which takes seconds on a busy
# machine and would hold up a robot that was asked to stop.
gc.freeze()
sys.exit(code)
