"""``python -m taplab``: the command line, for an environment whose scripts are not on PATH."""

from taplab.workflow.cli import main

raise SystemExit(main())
