"""The model layer's errors."""

__all__ = ['ModelFileError']


class ModelFileError(ValueError):
    """A model file that cannot be used (the message names the file and the key)."""
