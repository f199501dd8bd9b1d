"""Studies on the local shim: the paper's scenarios, comparisons, reproduction, sweeps, figures.

Modules are imported explicitly; nothing is loaded here.
"""
