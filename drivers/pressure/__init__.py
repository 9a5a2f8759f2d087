"""pressure drivers: one module per product protocol."""
