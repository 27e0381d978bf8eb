"""Instruction counts per call and estimated cycles, from a qemu-arm execution trace.

``qemu-arm -singlestep -d exec,nochain`` logs one line per executed instruction with
its address and the symbol it lies in; :func:`calls` cuts the trace into calls, entry
(the first instruction of an entry point reached from the harness) to return (the next
instruction back in the harness), and :func:`cycles` weighs each executed instruction by
a cost table (the disassembly of the linked program gives each address its mnemonic).

The cycle counts are **estimates**, not measurements:

- Cortex-M4 (:data:`M4_CYCLES`): the costs of the *Cortex-M4 Technical Reference
  Manual* (ARM DDI 0439B), table 3-1 (processor instructions: 1 cycle for data
  processing, 2 for a single load or store, 1 + N for a load or store of N registers,
  1 + P for a taken branch, P the pipeline refill of 1 to 3 cycles, taken here as 2;
  MLA/MLS 2, SDIV/UDIV 2 to 12, taken as 12) and table 7-1 (FPU: VDIV.F32 and VSQRT.F32
  14, VMLA/VMLS/VNMLA/VNMLS and the fused multiply-adds 3, VLDR/VSTR 2, VLDM/VSTM/VPUSH/
  VPOP 1 + N, other FPU instructions 1).  Wait states of the flash, pipelining of
  consecutive loads and the FPU's lazy stacking are not modelled.
- Cortex-M7 (:data:`M7_CYCLES`): ARM publishes no per-instruction table for the M7.  It
  is modelled as the M4 issuing one instruction per cycle (its dual issue would lower
  the count), loads from tightly coupled memory in 1 cycle, and the divide and square
  root latencies usually quoted for its FPv5 unit (F32 14, F64 30 cycles); a coarser
  estimate than the M4's.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

__all__ = ["M4_CYCLES", "M7_CYCLES", "Call", "CostTable", "calls", "cycles", "disassembly"]


@dataclass(frozen=True)
class CostTable:
    """Cycles per instruction class (see the module doc for the sources)."""

    name: str
    alu: int
    load: int
    multiple_base: int  # LDM/STM/PUSH/POP and VLDM/VSTM/VPUSH/VPOP: base + registers
    branch_taken: int
    fp_divide_f32: int
    fp_divide_f64: int
    fp_multiply_accumulate: int
    multiply_accumulate: int
    integer_divide: int


M4_CYCLES = CostTable("Cortex-M4 (ARM DDI 0439B tables 3-1, 7-1)", alu=1, load=2,
                      multiple_base=1, branch_taken=3, fp_divide_f32=14, fp_divide_f64=0,
                      fp_multiply_accumulate=3, multiply_accumulate=2, integer_divide=12)
M7_CYCLES = CostTable("Cortex-M7 (single-issue model, see the module doc)", alu=1, load=1,
                      multiple_base=1, branch_taken=3, fp_divide_f32=14, fp_divide_f64=30,
                      fp_multiply_accumulate=3, multiply_accumulate=2, integer_divide=12)

#: A line of ``objdump -d``: address, encoding, mnemonic, operands.
_DISASSEMBLY = re.compile(r"^\s*([0-9a-f]+):\s+([0-9a-f]{4}(?: [0-9a-f]{4})?)\s+(\S+)\s*(.*)$")
#: A line of the qemu exec log: the guest address and the symbol.
_TRACE = re.compile(rb"^Trace \d+: 0x[0-9a-f]+ \[[0-9a-f]+/([0-9a-f]+)/[0-9a-f]+/[0-9a-f]+\] ?"
                    rb"(\S*)")


@dataclass(frozen=True)
class Call:
    """One call, entry to return: the entry point, and the executed addresses."""

    entry: str
    addresses: tuple[int, ...]

    @property
    def instructions(self) -> int:
        return len(self.addresses)


def disassembly(text: str) -> dict[int, tuple[str, str, int]]:
    """address -> (mnemonic, operands, size in bytes) from ``objdump -d`` output."""
    table = {}
    for line in text.splitlines():
        match = _DISASSEMBLY.match(line)
        if match:
            address, encoding, mnemonic, operands = match.groups()
            table[int(address, 16)] = (mnemonic, operands.split(";")[0].strip(),
                                       2 * len(encoding.split()))
    return table


def calls(lines: Iterable[bytes], entries: Sequence[str], harness: Sequence[str]
          ) -> list[Call]:
    """The calls of the trace ``lines``: each starts at an instruction of an entry point
    (a symbol of ``entries``) following one in the harness (a symbol of ``harness``), and
    holds every instruction up to the next one in the harness."""
    found: list[Call] = []
    current: list[int] | None = None
    entry, previous = "", ""
    for line in lines:
        match = _TRACE.match(line)
        if not match:
            continue
        address, symbol = int(match[1], 16), match[2].decode()
        if current is None:
            if symbol in entries and previous in harness:
                current, entry = [address], symbol
        elif symbol in harness:
            found.append(Call(entry, tuple(current)))
            current = None
        else:
            current.append(address)
        previous = symbol
    return found


def _registers(operands: str) -> int:
    """Registers of a register list ``{r4-r7, lr}`` / ``{s16-s31}`` (ranges counted)."""
    inside = operands[operands.find("{") + 1:operands.find("}")]
    count = 0
    for part in filter(None, (p.strip() for p in inside.split(","))):
        if "-" in part:
            low, high = (int(re.sub(r"\D", "", x)) for x in part.split("-"))
            count += high - low + 1
        else:
            count += 1
    return count


def _cost(mnemonic: str, operands: str, table: CostTable, taken: bool) -> int:
    """The cycles of one executed instruction under ``table``."""
    m = mnemonic.lower().split(".")[0].rstrip("w")
    dtype = mnemonic.lower()
    if m in ("vdiv", "vsqrt"):
        return table.fp_divide_f64 if ".f64" in dtype else table.fp_divide_f32
    if m in ("vmla", "vmls", "vnmla", "vnmls", "vfma", "vfms", "vfnma", "vfnms"):
        return table.fp_multiply_accumulate
    if m in ("ldm", "ldmia", "ldmdb", "stm", "stmia", "stmdb", "push", "pop", "vldmia",
             "vldmdb", "vstmia", "vstmdb", "vpush", "vpop", "vldm", "vstm"):
        registers = _registers(operands)
        if ".f64" in dtype or (m.startswith("v") and "d" in operands.split("{")[-1][:2]):
            registers *= 2  # double registers move two words each
        return table.multiple_base + registers + (table.branch_taken - 1
                                                  if "pc" in operands else 0)
    if m.startswith(("ldr", "str", "vldr", "vstr", "ldrd", "strd")):
        return table.load
    if m in ("mla", "mls"):
        return table.multiply_accumulate
    if m in ("sdiv", "udiv"):
        return table.integer_divide
    if m in ("bl", "blx", "bx") or (m.startswith(("b", "cb")) and taken):
        return table.branch_taken
    return table.alu


def cycles(call: Call, code: dict[int, tuple[str, str, int]], table: CostTable) -> int:
    """The estimated cycles of ``call`` under ``table`` (a branch counts as taken when the
    next executed address is not the next instruction)."""
    total = 0
    addresses = call.addresses
    for k, address in enumerate(addresses):
        mnemonic, operands, size = code.get(address, ("nop", "", 2))
        taken = k + 1 < len(addresses) and addresses[k + 1] != address + size
        total += _cost(mnemonic, operands, table, taken)
    return total
