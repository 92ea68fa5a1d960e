"""Running experiments: specs and profiles, shards, the manifest, provenance, the run log,
the CLI and the executor.  Areas add their experiments (``specs``) without being imported."""
