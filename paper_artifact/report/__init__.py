"""On top: CLAIMS.md, the README's tables, the forest plot, verify, the audit, the render driver."""
