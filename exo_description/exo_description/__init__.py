"""exo_description."""
