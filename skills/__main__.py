"""``python -m skills``: the ``skills`` command (:mod:`skills.apps.commands.main`)."""

from skills.apps.commands.main import main

raise SystemExit(main())
