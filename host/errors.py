"""Errors about files that users write (floorplans, scenarios, table images).

Every message names the file, the key and the reason, so that the ``bengala`` command can print
it as one line and exit with status 2 instead of a traceback.
"""


class InputError(Exception):
    """A user-supplied file or value is wrong.

    :param source: the file (or other origin) the value came from
    :param key: the TOML key path, e.g. ``rooms[0].length`` (empty when the whole file is wrong)
    :param reason: what is wrong, in words a user understands
    """

    def __init__(self, source: str, key: str, reason: str) -> None:
        super().__init__(source, key, reason)
        self.source = str(source)
        self.key = key
        self.reason = reason

    def __str__(self) -> str:
        where = f"{self.source}: {self.key}" if self.key else self.source
        return f"{where}: {self.reason}"
