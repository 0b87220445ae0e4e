"""Sub-commands of the ``dsmc`` console script."""
