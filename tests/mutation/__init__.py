"""Mutation testing of mbopt's numerical cores (see ``docs/developer/mutation.md``)."""
