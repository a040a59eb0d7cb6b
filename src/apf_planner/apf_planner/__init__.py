"""apf_planner package."""
