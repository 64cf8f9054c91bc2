"""The one error of a model problem, shared by the plant layer."""


class ModelError(ValueError):
    """A model problem; str() is one line naming the key (and the file)."""

    def __init__(self, key: str, message: str):
        super().__init__(f"'{key}' {' '.join(str(message).split())}")
        self.key = key
