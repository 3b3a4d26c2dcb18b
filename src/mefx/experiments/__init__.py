"""Reproductions of the paper's experiments and the sweep engine that runs their cases."""
