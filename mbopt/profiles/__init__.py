"""Substrate profiles ``eta(x, t)`` as symbolic CasADi expressions."""

from mbopt.profiles.profile import Profile, parse_expression

__all__ = ["Profile", "parse_expression"]
