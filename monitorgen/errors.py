"""The project's one user-facing error type.

Anything a user can get wrong (arguments, input folders, files) raises :class:`MonitorgenError` with a
one-line message; the CLI prints ``Error: <message>`` and exits with status 2, never a traceback.
"""


class MonitorgenError(Exception):
    """Bad input or an impossible request, explained in one line."""

    exit_code = 2
