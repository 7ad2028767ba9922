"""The physics on top of the runs: contacts and yields, the trap model, DWS, fits and figures.

The modules work on arrays; ``pipeline/`` reads run directories (through
:class:`taplab.workflow.rundata.RunData`) and chains them into what the ``cmd_*`` commands do.
"""
