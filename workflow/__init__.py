"""What to run and running it: protocols, decks, LIGGGHTS, and the run-directory format.

Imports nothing of :mod:`taplab.analysis`; :class:`taplab.workflow.rundata.RunData` is the one
reader of a run directory.
"""
