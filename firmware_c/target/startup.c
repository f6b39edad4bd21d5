/* Minimal Cortex-M start for QEMU mps2-an386 (M4F) and mps2-an385 (M3, the fixed-point build) with newlib semihosting (rdimon): vector table, .data/.bss
 * set-up, FPU enabled before any float instruction, then main(); its return value is the exit status. */
#include <stdint.h>
#include <stdlib.h>

extern uint32_t __etext, __data_start, __data_end, __bss_start, __bss_end, __stack_top;
extern int main(void);
extern void initialise_monitor_handles(void);
void idm_reset_handler(void);
void idm_fault_handler(void);
void _init(void);
void _fini(void);

void _init(void) {}
void _fini(void) {}

void idm_fault_handler(void)
{
    exit(99);
}

#define H(f) ((uintptr_t)(f))
__attribute__((section(".vectors"), used)) static const uintptr_t vectors[16] = {
    (uintptr_t)&__stack_top, H(idm_reset_handler), H(idm_fault_handler), H(idm_fault_handler),
    H(idm_fault_handler), H(idm_fault_handler), H(idm_fault_handler), 0u, 0u, 0u, 0u, H(idm_fault_handler),
    H(idm_fault_handler), 0u, H(idm_fault_handler), H(idm_fault_handler),
};

void idm_reset_handler(void)
{
    uint32_t *src = &__etext;
    uint32_t *dst;
#if defined(__ARM_FP)
    volatile uint32_t *cpacr = (volatile uint32_t *)0xE000ED88u;
#endif
    for (dst = &__data_start; dst < &__data_end; dst++) {
        *dst = *src++;
    }
    for (dst = &__bss_start; dst < &__bss_end; dst++) {
        *dst = 0u;
    }
#if defined(__ARM_FP)
    *cpacr |= (0xFu << 20u); /* CP10, CP11 full access: the FPU (the Cortex-M3 build has none) */
    __asm volatile("dsb\n\tisb" ::: "memory");
#endif
    initialise_monitor_handles();
    exit(main());
}
