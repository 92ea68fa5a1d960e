"""``python -m paper_artifact.report``: runs ``paper_artifact.report.tables.main``."""
from paper_artifact.report import tables

raise SystemExit(tables.main())
