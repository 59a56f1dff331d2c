"""The `conav` subcommands (one module each) and what their options share."""


def optional_yes(value: str | None) -> bool | None:
    """A `--flag {yes,no}` option that overrides a config only when given: True, False or None."""
    return None if value is None else value == "yes"
