"""gelnet.mechanics (in progress)."""

__all__: list[str] = []
