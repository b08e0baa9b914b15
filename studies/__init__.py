"""Design-study scripts: each module is importable, cheap, and has a ``main``."""
