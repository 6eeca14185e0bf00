"""The one exception type the CLI turns into a clean message and a non-zero exit."""


class VinetrainError(Exception):
    """A problem with the user's input or environment, stated so that the user can fix it.

    The message should name the file or option at fault and what is wrong with it.
    """


class VinetrainWarning(UserWarning):
    """Something the user should know that does not stop the job (e.g. a region clipped to its image)."""
