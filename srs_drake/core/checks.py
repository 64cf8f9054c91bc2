"""One way for every parameter class to refuse a value: a ParameterError that names the
field, so a scenario loader can report it under the key the user wrote."""

__all__ = ["ParameterError", "Parameters", "require"]


class ParameterError(ValueError):
    """A parameter out of range. str(): "Owner.field reason"; .field and .reason apart."""

    def __init__(self, owner: str, field: str, reason: str):
        super().__init__(f"{owner}.{field} {reason}")
        self.owner, self.field, self.reason = owner, field, reason


def require(condition: bool, owner: str, field: str, reason: str) -> None:
    """Raises ParameterError(owner, field, reason) unless condition holds."""
    if not condition:
        raise ParameterError(owner, field, reason)


class Parameters:
    """Base of the parameter dataclasses: validated when constructed (and again by whoever
    loads them from a file, since YAML loading sets fields one by one)."""

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """ParameterError naming the first field out of range."""

    def require(self, condition: bool, field: str, reason: str) -> None:
        require(condition, type(self).__name__, field, reason)


def offsets(table) -> tuple[dict, int]:
    """({name: start}, total size) of an array layout given as ((name, size), ...)."""
    starts, n = {}, 0
    for name, size in table:
        starts[name] = n
        n += size
    return starts, n
