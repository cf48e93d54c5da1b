"""Robots that only the control scenarios use.

The surgical KUKA iiwa (RAMIS), the rigid-flexible swab robot (OP-swab) and the
fixed-base iiwa of the sliding-mode experiment.
"""
