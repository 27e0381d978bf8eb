"""Firmware-grade controller C (``generated/firmware/``): the controller step alone, in
float and double, with guards, limits, any branch of heading and a status.

- :mod:`.layout`: what the step looks like from outside (its CasADi step, struct
  fields, status codes, constants);
- :mod:`.plausibility`: the plausibility limits of its inputs and state;
- :mod:`.program`: the step's SX instructions as straight-line C statements;
- :mod:`.emitter`: the C files and the README, rendered from ``templates/``.
"""

from .emitter import FIGURES_PATH, FirmwareSource, emit_step, firmware_sources, write_firmware
from .layout import (
    DT_MAX,
    HEADING_MAX,
    LAGS,
    PRECISIONS,
    SAFETY,
    STATE_TAGS,
    STATUS,
    TARGETS,
    Status,
    StepLayout,
    controller_layout,
    paper_layout,
    stable_periods,
    struct_fields,
)
from .plausibility import Plausibility, plausibility_limits

__all__ = [
    "DT_MAX",
    "FIGURES_PATH",
    "HEADING_MAX",
    "LAGS",
    "PRECISIONS",
    "SAFETY",
    "STATE_TAGS",
    "STATUS",
    "TARGETS",
    "FirmwareSource",
    "Plausibility",
    "Status",
    "StepLayout",
    "controller_layout",
    "emit_step",
    "firmware_sources",
    "paper_layout",
    "plausibility_limits",
    "stable_periods",
    "struct_fields",
    "write_firmware",
]
