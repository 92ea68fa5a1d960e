"""Fig. 5: one shared instance, every method's trajectory."""
