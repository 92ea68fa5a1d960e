"""Sec. VI-A and IV-V: the default configuration and the theory checks."""
