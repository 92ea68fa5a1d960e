"""The claim type and registry, band kinds, paired statistics, benchmark records, the judge
(every claim from the shards) and the guard against the committed baseline.  Areas
register their claims without being imported here by name."""
