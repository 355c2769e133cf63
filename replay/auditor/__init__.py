"""The independent ground-truth auditor: truth regenerated from the seed, commitments judged against it, the metrics."""
