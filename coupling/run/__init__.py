"""The coupled injection run (``heleshaw run``): case files, the coupling driver."""

from coupling.run.case import Case, load_case
from coupling.run.driver import RunResult, run_injection

__all__ = ["Case", "load_case", "run_injection", "RunResult"]
