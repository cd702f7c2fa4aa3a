"""The one exception type that reaches users as a single line and exit code 2."""


class UserError(Exception):
    """Bad input: the message says what is wrong, where, and what is allowed."""


class ConfigError(UserError):
    """A config or lap file that cannot be used (names the file, key or line)."""
