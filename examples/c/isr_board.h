/*
 * The board under isr_paper_robust.c: what the ISR example needs from the hardware and
 * the deployment.  A real board implements the functions with its encoders, IMU and
 * motor drivers; `dcl-sym pil` implements them with the robot model on the emulated
 * STM32F405.  board_config.h (the board's own) defines the constants.
 */
#ifndef ISR_BOARD_H
#define ISR_BOARD_H

#include <stdint.h>

#include "board_config.h"
/* board_config.h defines:
 *   BOARD_PARAMS            {p[0], ...}: the step's parameters p (see its header)
 *   BOARD_TAU_MAX           {left, right}: torque limit per wheel [N m]
 *   BOARD_DT_MAX            largest accepted dt [s] (at most the stable period of the lag)
 *   BOARD_LAG               samples of measurement lag of the deployment
 *   BOARD_RATE_HZ           sample rate [Hz] (SysTick)
 *   BOARD_CPU_HZ            SysTick clock: the processor clock [Hz]
 *   BOARD_FAULT_LIMIT       consecutive samples without an OK step before the safe stop
 *   BOARD_SYSTICK_PRIORITY  the SysTick priority byte (lower is more urgent) */

/* The actions of the example's status policy, reported with each sample. */
#define BOARD_APPLY 0u  /* status OK: the torque is applied */
#define BOARD_COAST 1u  /* a bad measurement: zero torque, the state kept */
#define BOARD_RESET 2u  /* the state was unusable: zero torque, the state reset */
#define BOARD_REINIT 3u /* the configuration was corrupted: zero torque, init again */
#define BOARD_STOP 4u   /* safe stop, latched: zero torque from now on */

/* Clocks, pins, drivers: before the controller starts. */
void board_init(void);
/* In the ISR: the latest measurement q (x [m], y [m], theta [rad]), nu (v [m/s],
 * omega [rad/s]), the reference sample ref (9) and dt, the time since the previous
 * call [s] (0 at the first). */
void board_measure(float q[3], float nu[2], float ref[9], float *dt);
/* In the ISR: the torques to apply [N m], the step's status (-1: not stepped, stopped)
 * and the action taken. */
void board_actuate(const float tau[2], int status, uint32_t action);
/* The application's work outside the interrupt, called in a loop by main. */
void board_background(void);

#endif /* ISR_BOARD_H */
