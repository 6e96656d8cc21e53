"""Compile exported DOB C code with a test driver, as a firmware build would (strict C99)."""

import subprocess

from dobsyn.export import c_header, c_source


def compile_dob(tmp_path, dob, main_source: str, source: str | None = None):
    """dob.h, dob.c (``source``, default the exported one) and main.c in ``tmp_path``, built
    with ``cc -std=c99 -pedantic -Werror``; returns the executable's path."""
    tmp_path.mkdir(parents=True, exist_ok=True)
    (tmp_path / "dob.h").write_text(c_header(dob))
    (tmp_path / "dob.c").write_text(c_source(dob) if source is None else source)
    (tmp_path / "main.c").write_text(main_source)
    exe = tmp_path / "dobtest"
    subprocess.run(["cc", "-std=c99", "-O2", "-Wall", "-Wextra", "-pedantic", "-Werror",
                    "-o", str(exe), str(tmp_path / "main.c"), str(tmp_path / "dob.c")],
                   check=True, capture_output=True)
    return exe
