"""Statistics from the results log only, and the verification of the paper's released numbers."""
