"""vo2rig: self-sensing deflection control of VO2-coated microbenders."""

__version__ = "0.1.0"
