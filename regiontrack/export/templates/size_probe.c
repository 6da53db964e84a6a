/*
 * size_probe.c - smallest firmware that calls the controller, to measure its
 * flash/RAM footprint including the math library functions it pulls in.
 * Built twice (with and without -DRT_PROBE_BASELINE); the difference of the
 * two images is the controller's share.  Exported by regiontrack.
 */
#include "regiontrack_controller.h"

volatile rt_real probe_in[1 + 12 + RT_N_THETA_ALLOC];
volatile rt_real probe_out;

int main(void)
{
#ifndef RT_PROBE_BASELINE
    static rt_real work[RT_CONTROLLER_WORK_REALS];
    static rt_int iwork[RT_CONTROLLER_WORK_INTS];
    static rt_controller_t ctrl;
    static rt_controller_output_t out;
    rt_real x[1 + 12 + RT_N_THETA_ALLOC];
    int i;
    for (i = 0; i < 1 + 12 + RT_N_THETA_ALLOC; ++i) x[i] = probe_in[i];
    rt_controller_init(&ctrl, work, RT_CONTROLLER_WORK_REALS, iwork, RT_CONTROLLER_WORK_INTS, NULL);
    rt_controller_step(&ctrl, x[0], x + 1, x + 7, (rt_real)0.01, &out);
    probe_out = out.tau[0];
#else
    probe_out = probe_in[0];
#endif
    return 0;
}
