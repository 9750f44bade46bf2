"""exo_planner."""
