"""The mean-field contact trap model of Kabla & Debregeas (PRL 92, 035501, 2004).

``model``      :class:`~taplab.analysis.trap.model.TrapModel`, the solver's entry point
``solution``   what a solved model gives: F(t), tau(t_w), force distributions
``spectral``   the numerics: quadrature panels, the spectrum of the discrete renewal operator
``inputs``     model inputs (the paper's forms, functions, tables) as discrete measures
``forms``      the paper's omega_y and P_rej and their closed forms
``reference``  brute-force solutions (dense grid, Monte Carlo) to check the solver against
``fit``        the model's yield curve fitted to measured yield fractions
``figures``    the paper's Fig. 4 and the aging exponents (the only module using matplotlib)

The package depends on numpy, scipy and :mod:`taplab.workflow.errors` only: it knows nothing
of runs, DEM states or files.
"""
