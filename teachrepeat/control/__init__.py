"""Path tracking laws, the actuator commands and the safety supervisor. Pure."""
