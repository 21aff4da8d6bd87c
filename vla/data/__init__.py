"""Demonstrations: scripted experts, robomimic-format HDF5, the chunk data module."""
