/* Linker script of the ISR example for an STM32F405 (1 MB flash, 128 kB SRAM; the
 * 64 kB CCM RAM is left unused).  Two stacks: handlers run on the main stack (MSP,
 * _handler_stack_size, its own region so that its high-water mark is the interrupts'
 * alone), thread code on the process stack (PSP, the rest of the RAM above the heap-less
 * .bss).  No heap: nothing here allocates. */
ENTRY(Reset_Handler)

MEMORY {
  FLASH (rx) : ORIGIN = 0x08000000, LENGTH = 1024K
  RAM (rwx)  : ORIGIN = 0x20000000, LENGTH = 128K
}

_handler_stack_size = 2K;
_thread_stack_size = 16K;

SECTIONS {
  .isr_vector : {
    KEEP(*(.isr_vector))
  } > FLASH

  .text : {
    . = ALIGN(4);
    /* the controller step and the interrupt code, together: one address range */
    _control_start = .;
    *isr_paper_robust.o(.text .text.*)
    *dcl_*_f32.o(.text .text.*)
    _control_end = .;
    *(.text .text.*)
    *(.rodata .rodata.*)
    . = ALIGN(4);
  } > FLASH

  .ARM.exidx : { *(.ARM.exidx*) } > FLASH

  _data_load = LOADADDR(.data);
  .data : {
    . = ALIGN(4);
    _data_start = .;
    *(.data .data.*)
    . = ALIGN(4);
    _data_end = .;
  } > RAM AT > FLASH

  .bss (NOLOAD) : {
    . = ALIGN(4);
    _bss_start = .;
    *(.bss .bss.* COMMON)
    . = ALIGN(4);
    _bss_end = .;
  } > RAM

  .stacks (NOLOAD) : {
    . = ALIGN(8);
    _thread_stack_bottom = .;
    . += _thread_stack_size;
    _thread_stack_top = .;
    _handler_stack_bottom = .;
    . += _handler_stack_size;
    _handler_stack_top = .;
  } > RAM
}
