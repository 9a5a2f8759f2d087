"""dvl drivers: one module per product protocol."""
