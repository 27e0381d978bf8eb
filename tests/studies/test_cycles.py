from dcl_sym.studies import cycles as cy

OBJDUMP = """
00008000 <harness>:
    8000:	f000 f802 	bl	8008 <f_step>
    8004:	bd10      	pop	{r4, pc}
00008008 <f_step>:
    8008:	ee80 0a20 	vdiv.f32	s0, s0, s1
    800c:	eeb1 0ac0 	vsqrt.f32	s0, s0
    8010:	ed2d 8b04 	vpush	{d8-d9}
    8014:	6803      	ldr	r3, [r0, #0]
    8016:	d001      	beq.n	801c <f_step+0x14>
    8018:	e92d 41f0 	stmdb	sp!, {r4, r5, r6, r7, r8, lr}
    801c:	4770      	bx	lr
"""


def _line(address, symbol):
    return f"Trace 0: 0x7f00 [00800400/{address:08x}/00000000/00000201] {symbol}\n".encode()


def test_calls_run_from_entry_to_the_return_into_the_harness():
    trace = [_line(0x8000, "harness"), _line(0x8008, "f_step"), _line(0x800c, "f_step"),
             _line(0x9000, "sinf"), _line(0x801c, "f_step"), _line(0x8004, "harness"),
             _line(0x8000, "harness"), _line(0x8008, "f_step"), _line(0x8004, "harness")]
    found = cy.calls(trace, ["f_step"], ["harness"])
    assert [c.instructions for c in found] == [4, 1]
    assert found[0].addresses == (0x8008, 0x800C, 0x9000, 0x801C)
    # an entry point reached from elsewhere than the harness does not start a call
    assert cy.calls([_line(0x9000, "sinf"), _line(0x8008, "f_step"),
                     _line(0x8004, "harness")], ["f_step"], ["harness"]) == []


def test_disassembly_and_the_cost_tables():
    code = cy.disassembly(OBJDUMP)
    assert code[0x8008] == ("vdiv.f32", "s0, s0, s1", 4)
    assert code[0x8014] == ("ldr", "r3, [r0, #0]", 2)
    m4, m7 = cy.M4_CYCLES, cy.M7_CYCLES
    costs = {address: cy._cost(*code[address][:2], m4, taken=False) for address in code}
    assert costs[0x8008] == costs[0x800C] == 14  # VDIV, VSQRT: 14 cycles on the M4
    assert costs[0x8010] == 1 + 4  # two double registers: four words
    assert costs[0x8014] == 2 and costs[0x8016] == 1  # a load; a branch not taken
    assert costs[0x8018] == 1 + 6
    assert costs[0x8004] == 1 + 2 + 2  # pop with pc: the refill
    assert cy._cost("beq.n", "", m4, taken=True) == 3
    assert cy._cost("vdiv.f64", "d0, d0, d1", m7, taken=False) == 30
    assert cy._cost("ldr", "r0, [r1]", m7, taken=False) == 1


def test_cycles_of_a_call_follow_the_taken_branches():
    code = cy.disassembly(OBJDUMP)
    taken = cy.Call("f_step", (0x8014, 0x8016, 0x801C))  # beq taken to 801c
    fallthrough = cy.Call("f_step", (0x8014, 0x8016, 0x8018))
    assert cy.cycles(taken, code, cy.M4_CYCLES) == 2 + 3 + 3
    assert cy.cycles(fallthrough, code, cy.M4_CYCLES) == 2 + 1 + 7
