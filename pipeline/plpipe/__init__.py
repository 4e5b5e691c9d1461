"""plpipe: precise end-effector positions from passive link systems.

The method follows Sato, Takata and Okada, "Optimal Design of Passive Link
Systems and Sensor Fusion for Precise Position Measurement of Robot
End-Effector" (see the README for the equation numbers used in the code).
"""

__version__ = "0.1.0"
