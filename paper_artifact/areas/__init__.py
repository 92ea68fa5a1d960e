"""One folder per paper figure or table: its experiments, its claims with their measures
(``claims.py``), its figures."""
