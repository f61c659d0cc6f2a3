"""The simulated rover: physics, sensors speaking the real wire formats, a scripted person."""
