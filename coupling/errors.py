"""Exceptions shared by the whole package."""


class UserError(Exception):
    """Bad input that the user can fix (case file, arguments, missing files).

    The CLI prints its message as one line and exits with status 2; the message must name
    what is wrong (the key, the file, the value) and, where possible, what would be right.
    """


class NumericalError(RuntimeError):
    """The numerics failed: a solver did not converge, a field went NaN, overlaps too deep.

    Raised by kernels with a message that names the quantity and its value; drivers report
    it and mark the run as failed, keeping everything already written.
    """


class InvalidInputError(UserError, ValueError):
    """Bad argument to a kernel (pressure, exchange) or a parameter set.

    Both a ``UserError`` (drivers print it as one line) and a ``ValueError`` (the usual
    Python contract for a bad argument value). The message names the argument and says why.
    """
