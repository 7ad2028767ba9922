"""taplab from Python: open runs, read their tables, states and fits, run protocols.

The public face of the library (``docs/python.md`` shows each part in a short example)::

    import taplab

    run = taplab.run("tiny", out="tiny")     # a shipped protocol (or a .toml file) -> a Run
    run = taplab.open("tiny")                # a run directory -> Run; a set or a sweep -> RunSet
    run.taps                                 # summary.json's per-tap table (pandas.DataFrame)
    run.state(run.kept_taps[-1]).position    # a kept rest state's arrays (numpy, SI units)
    run.analyze(); run.compute_fit()         # taplab analyze / taplab fit, then reread
    run.fit                                  # fit.json as a dict (None before a fit)
    taplab.TrapModel(0.05).solve([1, 10, 100]).F
    taplab.open_campaign("convergence").records

Names are loaded on first use (a module ``__getattr__``): ``import taplab`` imports neither
the run readers nor numpy, h5py, pandas, scipy or matplotlib, so that ``taplab --help`` stays
fast. The command line and the physics live in the subpackages :mod:`taplab.workflow` and
:mod:`taplab.analysis`, which never import this package.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from taplab.analysis.trap.model import TrapModel
    from taplab.campaigns import Campaign, open_campaign
    from taplab.launch import run
    from taplab.runs import Run, State
    from taplab.sets import RunSet, open
    from taplab.tables import TAP_UNITS
    from taplab.trap_model import solve_trap_model
    from taplab.workflow.errors import (
        ConfigError,
        DataError,
        InputError,
        SimulationError,
        TaplabError,
    )

__version__ = "0.1.0"

#: public name -> (module, attribute), imported on first use
_LAZY: dict[str, tuple[str, str]] = {
    "open": ("taplab.sets", "open"),
    "Run": ("taplab.runs", "Run"),
    "RunSet": ("taplab.sets", "RunSet"),
    "State": ("taplab.runs", "State"),
    "TAP_UNITS": ("taplab.tables", "TAP_UNITS"),
    "run": ("taplab.launch", "run"),
    "TrapModel": ("taplab.analysis.trap.model", "TrapModel"),
    "solve_trap_model": ("taplab.trap_model", "solve_trap_model"),
    "Campaign": ("taplab.campaigns", "Campaign"),
    "open_campaign": ("taplab.campaigns", "open_campaign"),
    "TaplabError": ("taplab.workflow.errors", "TaplabError"),
    "InputError": ("taplab.workflow.errors", "InputError"),
    "DataError": ("taplab.workflow.errors", "DataError"),
    "ConfigError": ("taplab.workflow.errors", "ConfigError"),
    "SimulationError": ("taplab.workflow.errors", "SimulationError"),
}

__all__ = ["TAP_UNITS", "Campaign", "ConfigError", "DataError", "InputError", "Run", "RunSet",
           "SimulationError", "State", "TaplabError", "TrapModel", "open", "open_campaign", "run",
           "solve_trap_model"]


def __getattr__(name: str) -> Any:
    try:
        module, attr = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'taplab' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module), attr)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})
