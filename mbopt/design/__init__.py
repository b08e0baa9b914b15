"""Distributed leg design of model A: segment matrices, exact costs, certificates."""
