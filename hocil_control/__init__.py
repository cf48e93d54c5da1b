"""Tracking control: hierarchical QPs and neural solvers (see the open issues)."""
