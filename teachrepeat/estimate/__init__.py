"""State estimation: articulated-vehicle models with Jacobians, and the EKF over them."""
