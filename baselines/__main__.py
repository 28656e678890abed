"""``python -m impact_gym.baselines``: the ``impact-gym`` command line."""

from impact_gym.baselines.cli import main

raise SystemExit(main())
