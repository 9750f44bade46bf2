"""exo_hardware."""
