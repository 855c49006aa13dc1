"""Compiles the ecoat OSL shader with Blender's own OSL compiler and fails on
any warning (warnings are errors here), printing the compiled size.

    .venv/bin/python tools/osl_check.py [SHADER.osl ...]

Used by ``./run lint`` and the tests. Cycles' compiler reports to the process's
standard error, so that is captured at the file-descriptor level.
"""

from __future__ import annotations

import os
import re
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_SHADERS = (ROOT / "osl" / "ecoat_coating.osl",)


def compile_shader(source: Path) -> tuple[bool, str, bytes]:
    """(compiled, compiler messages, .oso bytecode) for one shader."""
    import _cycles  # Cycles' Python module, importable once bpy is

    with tempfile.TemporaryDirectory() as tmp:
        oso = Path(tmp) / (source.stem + ".oso")
        log = Path(tmp) / "oslc.log"
        sys.stderr.flush()
        saved = os.dup(2)
        with open(log, "wb") as sink:
            os.dup2(sink.fileno(), 2)
            try:
                ok = _cycles.osl_compile(str(source), str(oso))
            finally:
                os.dup2(saved, 2)
                os.close(saved)
        messages = log.read_text(errors="replace")
        return bool(ok) and oso.is_file(), messages, oso.read_bytes() if oso.is_file() else b""


def main(argv: list[str]) -> int:
    import bpy  # noqa: F401  (loads _cycles)

    shaders = [Path(a) for a in argv] or list(DEFAULT_SHADERS)
    failed = False
    for source in shaders:
        ok, messages, oso = compile_shader(source)
        problems = [line for line in messages.splitlines() if re.search(r"warning|error", line, re.IGNORECASE)]
        if not ok or problems:
            failed = True
            print(f"{source}: {'compiled with' if ok else 'failed:'} {len(problems)} message(s)")
            for line in problems or messages.splitlines():
                print(f"  {line}")
            continue
        texture_calls = len(re.findall(rb"^\s*texture\b", oso, re.MULTILINE))
        print(f"{source.name}: compiled clean, {len(oso) / 1e6:.2f} MB .oso, {texture_calls} texture() calls")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
