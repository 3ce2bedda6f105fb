"""Preparation of the packing as the experiment makes it (paper section IV.B)."""
