"""`python -m gtp.service.cli`: the same entry point as the installed `gtp` command."""

from gtp.service.cli.main import main

raise SystemExit(main())
