"""Reproducing Daisaka & Ida (1999): the paper's values, its experiments as runs and checks, the
analysis of a run file (summary) and the report (reproduce)."""
