"""Reproduction of the paper's tables (Jain, Tino, Cacciapuoti, Rosi): its printed numbers, the
parameter sets of its Tables 2 and 3, the studies that regenerate Tables 1 and 4-7, their files
and the comparison page (docs/paper-comparison.md). Built on analysis.model, which knows
nothing of the paper's tables.
"""
