/*
 * pil_main.c - processor-in-the-loop: the controller runs here, on the (emulated) Cortex-M4F,
 * once per control step; the plant runs on the host (`regiontrack pil`).
 * Exported by regiontrack @RT_VERSION@ for config @CONFIG_NAME@ (@PRECISION@ precision).
 *
 * Transport: two host files opened through semihosting (named pipes made by the host):
 *   pil_in   host -> target, one line per step: "s <t> <dt> <eta[6]> <v[6]>", every number
 *            the IEEE bits of an rt_real in hex; the line "q" ends the run.
 *   pil_out  target -> host, one line per step: "<status> <systick ticks of the call>
 *            <tau[6]> <theta_hat[RT_N_THETA]>" (theta_hat after the step's update).
 * Each step is one rt_controller_step(&ctrl, t, eta, v, dt, &out), timed with SysTick
 * (run QEMU with -icount shift=0: then 1 tick = a fixed number of emulated instructions).
 */
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "regiontrack_controller.h"

#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)

static rt_real work[RT_CONTROLLER_WORK_REALS];
static rt_int iwork[RT_CONTROLLER_WORK_INTS];
static rt_controller_t ctrl;
static rt_controller_output_t out;
static char line[64 + 15 * 20];

/* the next hex number of *cursor as the bits of an rt_real */
static rt_real read_real(const char **cursor)
{
    const char *c = *cursor;
    uint32_t words[2] = {0u, 0u};
    int n = 0;
    rt_real x;
    while (*c == ' ') ++c;
    for (; (*c >= '0' && *c <= '9') || (*c >= 'a' && *c <= 'f'); ++c, ++n) {
        uint32_t digit = (uint32_t)(*c <= '9' ? *c - '0' : *c - 'a' + 10);
        words[1] = (words[1] << 4) | (words[0] >> 28);
        words[0] = (words[0] << 4) | digit;
    }
    *cursor = c;
#if RT_REAL_IS_FLOAT
    memcpy(&x, &words[0], sizeof x);
#else
    memcpy(&x, words, sizeof x);   /* little endian: words[0] is the low half */
#endif
    (void)n;
    return x;
}

static void write_real(FILE *f, rt_real x)
{
#if RT_REAL_IS_FLOAT
    uint32_t bits;
    memcpy(&bits, &x, sizeof bits);
    fprintf(f, " %08lx", (unsigned long)bits);
#else
    uint32_t words[2];
    memcpy(words, &x, sizeof words);
    fprintf(f, " %08lx%08lx", (unsigned long)words[1], (unsigned long)words[0]);
#endif
}

int main(void)
{
    FILE *in = fopen("pil_in", "r");
    FILE *res = fopen("pil_out", "w");
    rt_real t, dt, eta[RT_N_ETA], v[RT_N_V];
    uint32_t s0, s1;
    int i, status;
    if (in == NULL || res == NULL) {
        printf("pil: cannot open pil_in / pil_out\n");
        return 1;
    }
    if (rt_controller_init(&ctrl, work, RT_CONTROLLER_WORK_REALS, iwork, RT_CONTROLLER_WORK_INTS, NULL) != RT_OK) {
        fprintf(res, "init failed\n");
        return 1;
    }
    SYST_RVR = 0xFFFFFFu;
    SYST_CSR = 5u;                                 /* enable, processor clock, no interrupt */
    while (fgets(line, sizeof line, in) != NULL && line[0] == 's') {
        const char *c = line + 1;
        t = read_real(&c);
        dt = read_real(&c);
        for (i = 0; i < RT_N_ETA; ++i) eta[i] = read_real(&c);
        for (i = 0; i < RT_N_V; ++i) v[i] = read_real(&c);
        SYST_CVR = 0u;
        s0 = SYST_CVR;
        status = rt_controller_step(&ctrl, t, eta, v, dt, &out);
        s1 = SYST_CVR;
        fprintf(res, "%d %lu", status, (unsigned long)((s0 - s1) & 0xFFFFFFu));
        for (i = 0; i < RT_N_TAU; ++i) write_real(res, out.tau[i]);
        for (i = 0; i < RT_N_THETA; ++i) write_real(res, ctrl.theta_hat[i]);
        fprintf(res, "\n");
        fflush(res);
    }
    fclose(res);
    return 0;
}
