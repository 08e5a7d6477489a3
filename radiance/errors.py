"""The two exception types users see: a bad input, and a stage that failed. The CLI reports each in one
line (``--debug`` prints the traceback)."""


class InputError(Exception):
    """Bad input or environment. The message names the file (or thing) and the fix, on one line."""


class StageError(Exception):
    """A stage that failed on good input (COLMAP crashed, a child fit died). The message says which stage
    and where its log is; the cause stays chained (``raise StageError(...) from exc``)."""


class Interrupted(Exception):
    """SIGINT or SIGTERM stopped a long stage at a clean point (what was done is saved). ``exit_code`` is
    the shell's: 130 for SIGINT, 143 for SIGTERM."""

    def __init__(self, signum: int):
        super().__init__(f"interrupted by signal {signum}")
        self.signum = signum
        self.exit_code = 128 + signum

    def __reduce__(self):  # rebuilt from its signal number when it crosses a process boundary
        return Interrupted, (self.signum,)
