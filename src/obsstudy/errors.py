"""The project's input-error type: bad models, parameters, settings or files.

Every message names the offending key, parameter or file and the allowed
values; the command line prints it as one line and exits with status 2.
"""


class InputError(ValueError):
    """Invalid user input (model id, parameter, setting, option, file)."""
