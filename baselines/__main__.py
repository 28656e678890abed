"""``python -m baselines``: the ``impact-gym`` command line."""

from baselines.cli import main

raise SystemExit(main())
