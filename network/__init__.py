"""Network stage: actuators joined by viscous tubes, driven by a pressure schedule."""
