"""Fig. 2 and 3: the sweeps over area, noise, density and gain, and the headline."""
