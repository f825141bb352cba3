"""``python -m baselines.optimal``: the command of :mod:`baselines.optimal.cli`."""

from baselines.optimal.cli import main

raise SystemExit(main())
