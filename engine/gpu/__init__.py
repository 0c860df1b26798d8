"""GPU: the only package that imports moderngl."""
