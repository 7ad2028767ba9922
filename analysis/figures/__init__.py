"""The figures of the analyses (matplotlib, imported in the functions that draw).

``contacts``  force distributions, mobilisation, omega_y, yield fractions (``taplab analyze``)
``fit``       g(t_w, t), tau(t_w), compaction, the model comparison, exponents (``taplab fit``)
``report``    what the report draws itself when no analysis did (the compaction overview)
``replicas``  pack-to-pack bands of a replica set
``canvas``    the headless pyplot and the save every figure goes through

The trap model's own figures are in :mod:`taplab.analysis.trap.figures`.
"""
