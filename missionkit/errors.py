"""Errors raised for a user's bad input: the CLI prints them as one line and exits 2."""


class InputError(ValueError):
    """Bad user input (a field file, a fleet file, an option); the message names the input."""


class FleetError(InputError):
    """A fleet file that cannot be used; the message names the file and the key."""


class FieldError(InputError):
    """A field file that cannot be used; the message names the file and the problem."""
