"""The language: grammar to parsed, checked models (parser, model, check, the key table, overrides)."""
