"""The one error type of the data layer, so programs can catch bad input in one place."""


class DataError(ValueError):
    """Unreadable or inconsistent input data; the message names the file or topic."""
