"""The one error type the add-on's logic raises; operators turn it into a report."""


class EcoatError(Exception):
    """A problem a user can act on; the message names the file and what is wrong."""
