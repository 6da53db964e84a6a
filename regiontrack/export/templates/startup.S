/*
 * startup.S - minimal Cortex-M4F startup for QEMU mps2-an386 with newlib semihosting
 * (link with --specs=rdimon.specs).  Exported by regiontrack.
 *
 * Reset: enable the FPU (CP10/CP11) before any VFP instruction, copy .data
 * from flash to RAM, zero .bss, set up semihosting stdio, run main, exit with
 * its status.  The stack stays where the vector table puts it (top of the
 * linker's RAM region); rdimon's own _start would move it.
 * Any fault or interrupt ends the run through semihosting SYS_EXIT, so QEMU
 * exits with status 1 instead of hanging.
 */
    .syntax unified
    .cpu cortex-m4
    .thumb

    .section .isr_vector,"a",%progbits
    .align 2
    .global __isr_vector
__isr_vector:
    .word __stack_top          /* initial SP */
    .word Reset_Handler
    .rept 14                   /* NMI .. SysTick */
    .word Fault_Handler
    .endr

    .text
    .thumb_func
    .global Reset_Handler
Reset_Handler:
    ldr   r0, =0xE000ED88      /* CPACR |= 0xF << 20: CP10/CP11 full access */
    ldr   r1, [r0]
    orr   r1, r1, #(0xF << 20)
    str   r1, [r0]
    dsb
    isb
    ldr   r0, =_sidata         /* copy .data flash -> RAM */
    ldr   r1, =_sdata
    ldr   r2, =_edata
1:  cmp   r1, r2
    bhs   2f
    ldr   r3, [r0], #4
    str   r3, [r1], #4
    b     1b
2:  ldr   r1, =__bss_start__   /* zero .bss */
    ldr   r2, =__bss_end__
    movs  r3, #0
3:  cmp   r1, r2
    bhs   4f
    str   r3, [r1], #4
    b     3b
4:  bl    initialise_monitor_handles
    bl    __libc_init_array
    movs  r0, #0
    movs  r1, #0
    bl    main
    bl    exit
5:  b     5b

    .thumb_func
    .global Fault_Handler
Fault_Handler:                 /* semihosting SYS_EXIT: QEMU exits with status 1 */
    movs  r0, #0x18
    ldr   r1, =0x20023         /* ADP_Stopped_RunTimeErrorUnknown */
    bkpt  0xab
6:  b     6b
    .pool
