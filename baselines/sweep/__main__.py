"""``python -m baselines.sweep SPEC.yml --out DIR``: the command of :mod:`baselines.sweep.run`."""

import sys

from baselines.sweep.run import SweepError, main
from baselines.sweep.spec import SpecError

try:
    main()
except (SpecError, SweepError) as e:
    print(f"error: {e}", file=sys.stderr)
    sys.exit(2)
