"""Software-in-the-loop: the plant and the wire side of the sensors and thrusters."""
