"""The evaluation harness: the bench grid and its runner, the paper's claims, tables, the results page and
plots."""
