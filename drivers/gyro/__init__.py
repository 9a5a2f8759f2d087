"""gyro drivers: one module per product protocol."""
