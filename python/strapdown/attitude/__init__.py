"""Attitude estimation: thin Python wrappers over the C core."""
