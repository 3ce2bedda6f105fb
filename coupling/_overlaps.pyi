# Stub of the C extension coupling/_overlaps.c (built by setup.py).
from typing import Any

def group(x: Any, y: Any, r: Any, sel: Any, si: Any, sj: Any, k: int, x0: float, h: float, n: int,
          areas: Any, cells: Any) -> None: ...
