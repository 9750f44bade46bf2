"""exo_controller."""
