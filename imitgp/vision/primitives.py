"""All built-in primitives: importing this module registers them."""

from imitgp.vision import integral, motion, scalar, spatial, temporal  # noqa: F401
