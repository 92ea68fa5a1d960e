"""The model: the world (one rate formula), scenarios and random streams, energy, fleet,
obstacle, faults, the certified lower bound, Solution and the one scorer."""
