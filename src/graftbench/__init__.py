"""graftbench."""
