"""Sec. VI-G: the compute table."""
