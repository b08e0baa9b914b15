"""Files in and out: text and TOML reading with one-line errors, the scenario schema
validator, atomic writes, and the resumable result log."""
