"""Plain functions that take a run directory and options and return results.

Each step reads the run through :class:`taplab.workflow.rundata.RunData`; the ``cmd_*`` modules
only parse arguments, call these and print. ``contact_survey`` (``taplab contacts``) reads
LIGGGHTS contact dumps instead of a run directory.
"""
