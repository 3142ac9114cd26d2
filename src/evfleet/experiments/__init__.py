"""Experiments: runs to result tables, paper reproduction, figures, reports, sweeps."""
