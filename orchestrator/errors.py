"""The one exception type for bad user input (printed as one line, exit code 2)."""


class UserError(Exception):
    """Bad input from the user: what was wrong, which key or value, what is allowed."""
