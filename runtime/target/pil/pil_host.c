/* pil_host.c - the host build of the processor-in-the-loop firmware (the "sil" backend):
 * pil_app.c as it runs on the chip, with the chip's services replaced: the stage markers are
 * empty, an overrun is the sample's PIL_OVERRUN flag with factor > 1 (the firmware detects it
 * from SysTick), the busy work is skipped. */
#include "pil_app.h"

static const pil_sample *current;

void pil_mark_begin(void) {}
void pil_mark_est(void) {}
void pil_mark_ctl(void) {}
void pil_mark_stage(void) {}
void pil_mark_end(void) {}

uint32_t pil_ticks_since_begin(void)
{
    return (current->flags & PIL_OVERRUN) && current->factor > 1.0f ? 1u : 0u;
}

void pil_burn(uint32_t instructions) { (void)instructions; }

uint32_t pil_host_period(const pil_sample *in, pil_output *out)
{
    current = in;
    return pil_app_period(in, out);
}

/* sizeof the init, sample and output blocks: the host checks its dtypes against them. */
void pil_host_sizes(uint32_t out[3])
{
    out[0] = (uint32_t)sizeof(pil_init_block);
    out[1] = (uint32_t)sizeof(pil_sample);
    out[2] = (uint32_t)sizeof(pil_output);
}
