"""gelnet.yielding (in progress)."""

__all__: list[str] = []
