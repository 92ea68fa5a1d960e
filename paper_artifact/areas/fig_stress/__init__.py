"""Fig. 6: frozen deployment, the smoothness weight, the structural extensions."""
