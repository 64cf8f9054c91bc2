"""One way for every parameter class to refuse a value: a ParameterError that names the
field, so a scenario loader can report it under the key the user wrote."""

__all__ = ["ParameterError", "require"]


class ParameterError(ValueError):
    """A parameter out of range. str(): "Owner.field reason"; .field and .reason apart."""

    def __init__(self, owner: str, field: str, reason: str):
        super().__init__(f"{owner}.{field} {reason}")
        self.owner, self.field, self.reason = owner, field, reason


def require(condition: bool, owner: str, field: str, reason: str) -> None:
    """Raises ParameterError(owner, field, reason) unless condition holds."""
    if not condition:
        raise ParameterError(owner, field, reason)
