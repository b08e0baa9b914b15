"""Generic numerical building blocks (no model-specific code)."""
