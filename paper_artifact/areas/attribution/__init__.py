"""Why the comparative claims fail: one arm per released deviation, and the
artifact's own hypotheses X1-X3."""
