"""Analyses of trained policies: muscle synergies (robustness lives in the experiment specs)."""
