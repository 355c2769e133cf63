"""The composition root: the forestboard command line."""
