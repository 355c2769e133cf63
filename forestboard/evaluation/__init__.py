"""The evaluation harness: the bench grid, the paper's claims, tables, the results page and plots."""
