"""Generic numerical building blocks (no model-specific code): the symbolic matrix
exponential and first-order-hold simulation of linear systems."""
