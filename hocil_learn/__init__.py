"""Imitation learning trajectory sources (see the open issues)."""
