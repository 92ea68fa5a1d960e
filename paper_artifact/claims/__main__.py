"""``python -m paper_artifact.claims``: runs ``paper_artifact.report.claims.main``."""
from paper_artifact.report import claims

raise SystemExit(claims.main())
