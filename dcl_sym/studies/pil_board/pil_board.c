/*
 * The board of `dcl-sym pil` under examples/c/isr_paper_robust.c, on an emulated STM32F405
 * (qemu-system-arm -M netduinoplus2): the robot model in place of the sensors and motors.
 *
 * The world runs in thread mode (the process stack), between interrupts: after the ISR
 * of sample k it logs what the ISR saw and did, advances the plant over one period with
 * the torque held (the generated RK4 step of dcl_common.c, in double, as the host's
 * dcl_sym.sim.firmware_loop does) and publishes the measurement of sample k + 1.  While
 * it waits for the next interrupt it holds known values in every FP register and in
 * FPSCR (round towards zero, flush to zero, default NaN: not the handler's defaults) and
 * checks them after the interrupt: the FP context preserved.  At the samples of
 * PIL_GLITCHES it corrupts the measurement (a lost reading: NaN; a wild one: x = 1e6 m)
 * or flips a bit in the controller's RAM (its config; its state's tag), for the
 * example's status policy to act on.
 *
 * Output by semihosting: pil.bin, one record per sample (pil_record), then one summary
 * (pil_summary); qemu exits with 0 when all was written.
 */
#include <stdint.h>

#include "board_config.h"
#include "dcl_common.h"
#include "isr_board.h"

typedef struct {
  float in[15];       /* q (3), nu (2), ref (9), dt: the step's input */
  float tau[2];       /* the torque applied [N m] */
  int32_t status;     /* the step's status (-1: not stepped) */
  uint32_t action;    /* the policy's action (isr_board.h) */
  uint32_t stale;     /* 1: the world had not published this sample's measurement */
  uint32_t fp_checked; /* 1: the interrupt came while the FP registers were held */
  uint32_t fp_changed; /* FP registers (s0-s31, FPSCR) that differ after it */
} pil_record;

typedef struct {
  uint32_t magic;          /* 0x50494C31, "PIL1" */
  uint32_t samples;        /* records written (fewer than PIL_SAMPLES: a stale one ended it) */
  uint32_t handler_stack;  /* high-water mark of the main (handler) stack [B] */
  uint32_t handler_size;   /* its size [B] */
  uint32_t thread_stack;   /* high-water mark of the process (thread) stack [B] */
  uint32_t thread_size;    /* its size [B] */
} pil_summary;

extern uint32_t _handler_stack_bottom[], _handler_stack_top[];
extern uint32_t _thread_stack_bottom[], _thread_stack_top[];

#define PAINT 0xA5A5A5A5u
#define SYSTICK_CTRL (*(volatile uint32_t *)0xE000E010u)

/* ---- semihosting (ARM DUI 0471: SYS_OPEN, SYS_WRITE, SYS_CLOSE, SYS_EXIT) ---- */
static uint32_t semihost(uint32_t op, const void *arg) {
  register uint32_t r0 __asm__("r0") = op;
  register const void *r1 __asm__("r1") = arg;
  __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
  return r0;
}

static uint32_t log_file;

static void quit(int ok) {
  const uint32_t reason = ok ? 0x20026u : 0x20024u; /* ApplicationExit, RunTimeError */
  semihost(0x18u, (const void *)reason);
  for (;;) {
  }
}

static void log_write(const void *data, uint32_t size) {
  const uint32_t args[3] = {log_file, (uint32_t)data, size};
  if (semihost(0x05u, args) != 0u) quit(0); /* the bytes not written */
}

/* ---- the FP canary: every FP register held across an interrupt ---- */
static const uint32_t fp_pattern[33] __attribute__((used)) = {
    0x3F800001u, 0xBF800002u, 0x7FC00003u, 0x00000004u, 0x40490FDBu, 0xC0490FDBu,
    0x00800007u, 0x80000008u, 0x7F7FFFF9u, 0x3EAAAAABu, 0x0000000Bu, 0xFF80000Cu,
    0x4120000Du, 0x3DCCCCCEu, 0x7F80000Fu, 0x42C80010u, 0x3F000011u, 0xBF000012u,
    0x00000013u, 0x80000014u, 0x44FA0015u, 0xC4FA0016u, 0x38D1B717u, 0x00400018u,
    0x3F7FFF19u, 0xBE4CCC1Au, 0x4B18961Bu, 0xCB18961Cu, 0x3C23D71Du, 0x7FFFFF1Eu,
    0x0000001Fu, 0x47C35020u,
    0x03C0009Fu, /* FPSCR: default NaN, flush to zero, round towards zero, flags */
};
/* written by fp_wait alone: volatile, or the compiler takes it for the zeros of .bss */
static volatile uint32_t fp_seen[34] __attribute__((used)); /* s0-s31, FPSCR after, FPSCR as written (RAZ bits off) */

/* Load the pattern, wait until *count >= target (WFI with PRIMASK set, so that no
 * interrupt slips between the test and the wait), store what the registers hold. */
__attribute__((naked)) static void fp_wait(volatile uint32_t *count __attribute__((unused)),
                                           uint32_t target __attribute__((unused))) {
  __asm__ volatile(
      "vpush {s16-s31}\n\t"
      "ldr r2, =fp_pattern\n\t"
      "vldmia r2, {s0-s31}\n\t"
      "ldr r3, [r2, #128]\n\t"
      "vmsr fpscr, r3\n\t"
      "ldr r2, =fp_seen\n\t"
      "vmrs r3, fpscr\n\t"
      "str r3, [r2, #132]\n"
      "1:\n\t"
      "cpsid i\n\t"
      "ldr r3, [r0]\n\t"
      "cmp r3, r1\n\t"
      "bhs 2f\n\t"
      "wfi\n\t"
      "cpsie i\n\t"
      "b 1b\n"
      "2:\n\t"
      "cpsie i\n\t"
      "vstmia r2, {s0-s31}\n\t"
      "vmrs r3, fpscr\n\t"
      "str r3, [r2, #128]\n\t"
      "vpop {s16-s31}\n\t"
      "bx lr\n\t"
      ".ltorg");
}

/* ---- the world ---- */
static const double p_plant[] = PIL_P_PLANT;
static const double tau_d[PIL_SAMPLES][2] = PIL_TAU_D;
static double Y[PIL_N_PLANT] = PIL_Y0;
static float measured[14];         /* q, nu, ref of the published sample */
static volatile uint32_t published; /* the sample whose measurement is published */
static volatile uint32_t taken;     /* samples the ISR has taken */
static pil_record current;          /* what the ISR of the last sample saw and did */
/* the faults injected: {sample, kind}, sorted, ended by a sentinel */
static const uint32_t glitches[][2] = PIL_GLITCHES;
static uint32_t next_glitch;
/* the bytes a RAM fault flips, as a debugger would: one of the controller's config and
 * one of its state's tag, their addresses (from the linked image) given by the host on
 * the semihosting command line */
static volatile uint8_t *fault_config, *fault_state;

static uint32_t hex_word(const char **text) {
  uint32_t value = 0u;
  while (**text == ' ') ++*text;
  for (; **text != ' ' && **text != '\0'; ++*text) {
    const char c = **text;
    value = value * 16u + (uint32_t)(c <= '9' ? c - '0' : c - 'a' + 10);
  }
  return value;
}

static void fault_addresses(void) {
  static char line[64];
  uint32_t args[2];
  const char *text = line;
  args[0] = (uint32_t)line;
  args[1] = sizeof line;
  if (semihost(0x15u, args) != 0u) quit(0); /* SYS_GET_CMDLINE: "pil <config> <state>" */
  while (*text != ' ' && *text != '\0') ++text;
  fault_config = (volatile uint8_t *)hex_word(&text);
  fault_state = (volatile uint8_t *)hex_word(&text);
}

/* The measurement of sample k: the plant's q and nu, the reference at t = k T with the
 * plant's continuous theta_r (dcl_sym.controllers.closed_loop.reference_input). */
static void publish(uint32_t k) {
  double t = (double)k * PIL_PERIOD, signals[PIL_N_SIGNALS];
  const double *arg[1] = {&t};
  double *res[1] = {signals};
  int i;
  if (PIL_REFERENCE(arg, res, 0, 0, 0) != 0) quit(0);
  for (i = 0; i < 5; ++i) measured[i] = (float)Y[i];
  measured[5] = (float)signals[0];
  measured[6] = (float)signals[1];
  measured[7] = (float)Y[5];
  for (i = 2; i < 8; ++i) measured[6 + i] = (float)signals[i];
  published = k;
}

static void advance(uint32_t k, const float tau[2]) {
  double t = (double)k * PIL_PERIOD, h = PIL_PERIOD, next[PIL_N_PLANT];
  const double torque[2] = {(double)tau[0], (double)tau[1]};
  const double *arg[6] = {&t, Y, torque, tau_d[k], p_plant, &h};
  double *res[1] = {next};
  int i;
  if (PIL_PLANT_RK4(arg, res, 0, 0, 0) != 0) quit(0);
  for (i = 0; i < PIL_N_PLANT; ++i) Y[i] = next[i];
}

/* The bytes of a painted stack [bottom, top) written since it was painted. */
static uint32_t stack_used(const uint32_t *bottom, const uint32_t *top) {
  const uint32_t *word = bottom;
  while (word < top && *word == PAINT) ++word;
  return (uint32_t)((top - word) * 4);
}

/* The end of the run, after `written` records: the summary, then exit. */
static void finish(uint32_t written) {
  pil_summary summary;
  SYSTICK_CTRL = 0u;
  summary.magic = 0x50494C31u;
  summary.samples = written;
  summary.handler_stack = stack_used(_handler_stack_bottom, _handler_stack_top);
  summary.handler_size = (uint32_t)((_handler_stack_top - _handler_stack_bottom) * 4);
  summary.thread_stack = stack_used(_thread_stack_bottom, _thread_stack_top);
  summary.thread_size = (uint32_t)((_thread_stack_top - _thread_stack_bottom) * 4);
  log_write(&summary, sizeof summary);
  semihost(0x02u, &log_file);
  quit(1);
}

void board_init(void) {
  static const char name[] = "pil.bin";
  const uint32_t open[3] = {(uint32_t)name, 5u /* "wb" */, sizeof name - 1u};
  uint32_t *word, *sp;
  /* thread mode runs on the process stack: the main stack is free to paint, and the
   * process stack below this frame */
  for (word = _handler_stack_bottom; word < _handler_stack_top; ++word) *word = PAINT;
  __asm__ volatile("mov %0, sp" : "=r"(sp));
  for (word = _thread_stack_bottom; word < sp - 16; ++word) *word = PAINT;
  log_file = semihost(0x01u, open);
  if (log_file == 0xFFFFFFFFu) quit(0);
  fault_addresses();
  publish(0u);
}

void board_measure(float q[3], float nu[2], float ref[9], float *dt) {
  int i;
  for (i = 0; i < 3; ++i) q[i] = measured[i];
  for (i = 0; i < 2; ++i) nu[i] = measured[3 + i];
  for (i = 0; i < 9; ++i) ref[i] = measured[5 + i];
  *dt = taken ? PIL_DT : 0.0f;
  if (glitches[next_glitch][0] == taken) {
    if (glitches[next_glitch][1] == 1u) nu[0] = __builtin_nanf(""); /* a lost reading */
    if (glitches[next_glitch][1] == 2u) q[0] = 1.0e6f; /* finite, beyond any plausibility */
    if (glitches[next_glitch][1] == 3u) *fault_config ^= 0x10u; /* a RAM fault */
    if (glitches[next_glitch][1] == 4u) *fault_state ^= 0x10u;
    ++next_glitch;
  }
  for (i = 0; i < 3; ++i) current.in[i] = q[i];
  for (i = 0; i < 2; ++i) current.in[3 + i] = nu[i];
  for (i = 0; i < 9; ++i) current.in[5 + i] = ref[i];
  current.in[14] = *dt;
  current.stale = published != taken;
}

void board_actuate(const float tau[2], int status, uint32_t action) {
  current.tau[0] = tau[0];
  current.tau[1] = tau[1];
  current.status = status;
  current.action = action;
  taken = taken + 1u;
}

void board_background(void) {
  static uint32_t k;
  pil_record record;
  uint32_t i, before = taken;
  fp_wait(&taken, k + 1u);
  record = current;
  record.fp_checked = before < k + 1u;
  record.fp_changed = 0u;
  for (i = 0; i < 32; ++i) record.fp_changed += fp_seen[i] != fp_pattern[i];
  record.fp_changed += fp_seen[32] != fp_seen[33];
  log_write(&record, sizeof record);
  /* a stale sample: the plant step overran the period, the run ends there */
  if (++k == PIL_SAMPLES || record.stale) finish(k);
  advance(k - 1u, record.tau);
  publish(k);
}
