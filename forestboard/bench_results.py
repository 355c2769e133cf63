"""The results page (docs/results.md): placeholder until the paper comparison is written."""
