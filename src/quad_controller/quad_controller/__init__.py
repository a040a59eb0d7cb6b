"""quad_controller package."""
