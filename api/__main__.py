"""``python -m taplab``: the command line, for an environment whose scripts are not on PATH."""

from taplab.workflow.cli import main

if __name__ == "__main__":  # importing the module (pydoc, pkgutil) runs nothing
    raise SystemExit(main())
