"""The one exception type for bad user input (printed as one line, exit code 2)."""


class UserError(Exception):
    """Bad input from the user: what was wrong, which key or value, what is allowed."""


# The Python API's name for it (scara_cosim.ScenarioError): a scenario, an override, an option or a
# folder that cannot be used.  The same class, so the CLI and the API refuse the same things alike.
ScenarioError = UserError
"""Bad input to a command or a function of the API: a scenario, an override, an option or a folder that cannot
be used.  Its message is the one line the command line prints after ``scara-cosim CMD: error:``; nothing was
written."""
