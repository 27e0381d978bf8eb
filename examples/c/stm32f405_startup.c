/*
 * Start-up of the ISR example on an STM32F405 (Cortex-M4F): the vector table, the reset
 * handler and the default handlers; no vendor code.  The reset handler copies .data,
 * zeroes .bss, moves thread mode to the process stack (handlers keep the main stack:
 * stm32f405.ld), calls SystemInit (the FPU on: isr_paper_robust.c) and main.
 */
#include <stdint.h>

extern uint32_t _data_load[], _data_start[], _data_end[], _bss_start[], _bss_end[];
extern uint32_t _handler_stack_top[];

void SystemInit(void);
int main(void);
void Reset_Handler(void);
void start(void);
void Default_Handler(void);
void NMI_Handler(void) __attribute__((weak, alias("Default_Handler")));
void HardFault_Handler(void) __attribute__((weak, alias("Default_Handler")));
void MemManage_Handler(void) __attribute__((weak, alias("Default_Handler")));
void BusFault_Handler(void) __attribute__((weak, alias("Default_Handler")));
void UsageFault_Handler(void) __attribute__((weak, alias("Default_Handler")));
void SVC_Handler(void) __attribute__((weak, alias("Default_Handler")));
void DebugMon_Handler(void) __attribute__((weak, alias("Default_Handler")));
void PendSV_Handler(void) __attribute__((weak, alias("Default_Handler")));
void SysTick_Handler(void) __attribute__((weak, alias("Default_Handler")));

/* The core's 16 entries (the STM32F405's 82 peripheral interrupts are not used): the
 * initial main stack pointer, then the handlers. */
typedef union {
  void (*handler)(void);
  void *stack;
} vector_t;

__attribute__((section(".isr_vector"), used)) static const vector_t vectors[16] = {
    {.stack = _handler_stack_top}, {Reset_Handler}, {NMI_Handler}, {HardFault_Handler},
    {MemManage_Handler}, {BusFault_Handler}, {UsageFault_Handler}, {0}, {0}, {0}, {0},
    {SVC_Handler}, {DebugMon_Handler}, {0}, {PendSV_Handler}, {SysTick_Handler},
};

/* Thread mode on the process stack (CONTROL.SPSEL = 1) before any C runs on it. */
__attribute__((naked)) void Reset_Handler(void) {
  __asm__ volatile("ldr r0, =_thread_stack_top\n\tmsr psp, r0\n\tmovs r0, #2\n\t"
                   "msr control, r0\n\tisb\n\tb start");
}

__attribute__((used, noreturn)) void start(void) {
  uint32_t *src = _data_load, *dst;
  for (dst = _data_start; dst < _data_end;) *dst++ = *src++;
  for (dst = _bss_start; dst < _bss_end;) *dst++ = 0u;
  SystemInit();
  (void)main();
  for (;;) {
  }
}

/* An unexpected exception: stop here (a debugger shows where). */
void Default_Handler(void) {
  for (;;) {
  }
}
