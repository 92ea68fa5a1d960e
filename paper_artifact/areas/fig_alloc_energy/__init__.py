"""Fig. 4: allocation under fading and the energy weight."""
