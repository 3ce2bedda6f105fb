# Stub of the C extension coupling/pressure/_gs.c (built by setup.py).
from typing import Any

def sweep(indptr: Any, indices: Any, data: Any, diagpos: Any, inv_diag: Any, x: Any, b: Any,
          forward: int, chains: int) -> None: ...
