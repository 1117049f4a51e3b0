//! MPPI (placeholder until the planner lands).
