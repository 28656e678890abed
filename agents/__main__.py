"""``python -m impact_gym.agents``: the ``train`` subcommand on its own."""

from .cli import main

raise SystemExit(main())
