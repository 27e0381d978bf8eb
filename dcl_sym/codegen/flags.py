"""The C compiler flags, in one place: the strict compile every generated file passes
alone, the firmware's (strict, and clean of float promotion and conversion), and the
host build of a simulation library."""

from __future__ import annotations

__all__ = ["CFLAGS", "FIRMWARE_CFLAGS", "STRICT_CFLAGS"]

#: Flags of the strict compile every generated file must pass (alone).
STRICT_CFLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic")
#: The strict flags, and the float warnings the f32 firmware step is clean under too.
FIRMWARE_CFLAGS = (*STRICT_CFLAGS, "-Wdouble-promotion", "-Wfloat-conversion")
#: Flags of the library build: the strict ones every generated file passes, optimized.
CFLAGS = (*STRICT_CFLAGS, "-O2", "-fno-math-errno", "-fPIC", "-shared")
