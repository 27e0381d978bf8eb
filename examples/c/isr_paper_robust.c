/*
 * dcl_sym example: paper_robust's float step (generated/firmware/dcl_paper_robust_f32.c)
 * in the SysTick interrupt of a Cortex-M4F (STM32F405 at 168 MHz), bare metal.
 *
 *   - SystemInit enables the FPU (CPACR: CP10 and CP11 full access) with automatic and
 *     lazy stacking of the FP context (FPCCR.ASPEN, LSPEN): the handler may use the FPU
 *     whatever the interrupted code holds in s0-s15 and FPSCR.
 *   - SysTick_Handler runs once per sample: the board's measurement in, one step, the
 *     torque out, and a policy per status (controller_policy) instead of stopping at the
 *     first one that is not OK.
 *   - main initializes the controller from constants in flash, starts SysTick at the
 *     sample rate and leaves the rest of the time to the application.
 *
 * The board is what this file does not know (isr_board.h): its sensors, motors and
 * telemetry, the parameters p and the rate.  `dcl-sym pil --controller paper_robust`
 * builds this file with stm32f405_startup.c and stm32f405.ld for an emulated STM32F405
 * (qemu-system-arm -M netduinoplus2), with a board that closes the loop on the robot
 * model, and checks the torques against the host build of the same step.
 *
 * Built for a board of your own (its board_config.h and the functions of isr_board.h):
 *
 *   G=../../generated/firmware
 *   arm-none-eabi-gcc -mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard -O2 \
 *       -std=c99 -I$G -I. isr_paper_robust.c stm32f405_startup.c $G/dcl_paper_robust_f32.c \
 *       my_board.c -nostartfiles -T stm32f405.ld -Wl,--gc-sections -o robot.elf
 *
 * (-std=c99 as the verified build: under a gnu dialect GCC may fuse multiply-adds, which
 * round otherwise.)  The config is written by init and the setters only; to change a
 * limit while SysTick runs, call the setter with SysTick masked (BASEPRI at its
 * priority), or a step may see a half-written config (CONFIG_CORRUPTED, and the policy
 * below rebuilds it from flash, without the change).
 *
 * No vendor HAL: the few core registers are defined below as CMSIS names them
 * (ARMv7-M Architecture Reference Manual, B3.2 and B3.3).
 */
#include <stdint.h>

#include "dcl_paper_robust_f32.h"
#include "isr_board.h"

/* ---- Cortex-M4 core registers (CMSIS names) ---------------------------------------- */
typedef struct {
  volatile uint32_t CTRL, LOAD, VAL, CALIB;
} SysTick_Type;
#define SysTick ((SysTick_Type *)0xE000E010u)
#define SysTick_CTRL_ENABLE (1u << 0)
#define SysTick_CTRL_TICKINT (1u << 1)
#define SysTick_CTRL_CLKSOURCE (1u << 2) /* the processor clock */
#define SCB_CPACR (*(volatile uint32_t *)0xE000ED88u)
#define SCB_SHPR3 (*(volatile uint32_t *)0xE000ED20u) /* SysTick priority: bits 31:24 */
#define FPU_FPCCR (*(volatile uint32_t *)0xE000EF34u)
#define FPU_FPCCR_ASPEN (1u << 31) /* save the FP context on exception entry */
#define FPU_FPCCR_LSPEN (1u << 30) /* ... lazily: only once the handler uses the FPU */

static inline void dsb_isb(void) { __asm__ volatile("dsb\n\tisb" ::: "memory"); }

/* Called by the reset handler before main: the FPU on, before any FP instruction. */
void SystemInit(void) {
  SCB_CPACR |= (3u << 20) | (3u << 22); /* CP10, CP11: full access */
  dsb_isb();
  FPU_FPCCR |= FPU_FPCCR_ASPEN | FPU_FPCCR_LSPEN; /* the reset values; kept explicit */
}

/* ---- The controller: configuration in RAM, constants in flash ---------------------- */
static const float params[DCL_PAPER_ROBUST_F32_N_PARAMS] = BOARD_PARAMS;
static const float tau_max[2] = BOARD_TAU_MAX;

static dcl_paper_robust_f32_config cfg;
static dcl_paper_robust_f32_state state;
static volatile uint32_t faults;  /* consecutive samples without an OK step */
static volatile uint32_t stopped; /* latched safe stop: no torque until the MCU is reset */

static int controller_init(void) {
  int status = dcl_paper_robust_f32_init(params, tau_max, BOARD_DT_MAX, BOARD_LAG, &cfg);
  return status != DCL_PAPER_ROBUST_F32_OK ? status : dcl_paper_robust_f32_reset(&state);
}

/* What to do after a step, by its status; returns the action taken (isr_board.h).
 * The step has already written zero torque and left the state unchanged on any error. */
static uint32_t controller_policy(int status) {
  switch (status) {
    case DCL_PAPER_ROBUST_F32_OK:
      faults = 0u;
      return BOARD_APPLY;
    /* A bad measurement (a glitch, an encoder spike, a late sample): coast this sample,
     * keep the estimates, try the next one. */
    case DCL_PAPER_ROBUST_F32_NON_FINITE_INPUT:
    case DCL_PAPER_ROBUST_F32_IMPLAUSIBLE_INPUT:
    case DCL_PAPER_ROBUST_F32_DT_OUT_OF_RANGE:
    case DCL_PAPER_ROBUST_F32_HEADING_OUT_OF_RANGE:
      break;
    /* The controller state is unusable: start it again (the estimates are lost). */
    case DCL_PAPER_ROBUST_F32_STATE_OUT_OF_RANGE:
    case DCL_PAPER_ROBUST_F32_NUMERICAL_ERROR:
    case DCL_PAPER_ROBUST_F32_STATE_NOT_RESET:
      (void)dcl_paper_robust_f32_reset(&state);
      if (++faults > BOARD_FAULT_LIMIT) stopped = 1u;
      return stopped ? BOARD_STOP : BOARD_RESET;
    /* The configuration in RAM was overwritten: rebuild it from flash. */
    case DCL_PAPER_ROBUST_F32_CONFIG_CORRUPTED:
    case DCL_PAPER_ROBUST_F32_INVALID_PARAMETER:
      if (dcl_paper_robust_f32_init(params, tau_max, BOARD_DT_MAX, BOARD_LAG, &cfg) !=
          DCL_PAPER_ROBUST_F32_OK) {
        stopped = 1u;
        return BOARD_STOP;
      }
      if (++faults > BOARD_FAULT_LIMIT) stopped = 1u;
      return stopped ? BOARD_STOP : BOARD_REINIT;
    /* NULL_POINTER cannot come from this file, nor can a status it does not know: a
     * programming error, stop. */
    default:
      stopped = 1u;
      return BOARD_STOP;
  }
  if (++faults > BOARD_FAULT_LIMIT) stopped = 1u;
  return stopped ? BOARD_STOP : BOARD_COAST;
}

/* Once per sample, at the SysTick priority. */
void SysTick_Handler(void) {
  dcl_paper_robust_f32_input in;
  dcl_paper_robust_f32_output out;
  static const float zero[2] = {0.0f, 0.0f};
  int status;
  uint32_t action;
  if (stopped) {
    board_actuate(zero, -1, BOARD_STOP);
    return;
  }
  board_measure(in.q, in.nu, in.ref, &in.dt);
  status = dcl_paper_robust_f32_step(&cfg, &state, &in, &out);
  action = controller_policy(status);
  board_actuate(action == BOARD_APPLY ? out.tau : zero, status, action);
}

int main(void) {
  board_init();
  if (controller_init() != DCL_PAPER_ROBUST_F32_OK) stopped = 1u;
  SCB_SHPR3 = (SCB_SHPR3 & 0x00FFFFFFu) | ((uint32_t)BOARD_SYSTICK_PRIORITY << 24);
  SysTick->LOAD = BOARD_CPU_HZ / BOARD_RATE_HZ - 1u;
  SysTick->VAL = 0u;
  SysTick->CTRL = SysTick_CTRL_CLKSOURCE | SysTick_CTRL_TICKINT | SysTick_CTRL_ENABLE;
  for (;;) board_background(); /* the application's own work; interrupted each sample */
}
