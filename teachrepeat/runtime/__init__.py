"""The fixed-rate loop, the recorder, the clock and the ports they see."""
