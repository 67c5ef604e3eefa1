/* pil_semihost.h - the raw semihosting calls of the PIL firmware (and of the bench's echo and
 * libm firmware): BKPT 0xAB with the operation in r0 and its argument block in r1 (Arm's
 * semihosting specification; QEMU with -semihosting-config enable=on). */
#ifndef PIL_SEMIHOST_H
#define PIL_SEMIHOST_H

#include <stdint.h>
#include <string.h>

#define PIL_SYS_OPEN 0x01u
#define PIL_SYS_WRITE 0x05u
#define PIL_SYS_READ 0x06u

static inline uint32_t pil_semihost(uint32_t op, void *arg)
{
    register uint32_t r0 __asm__("r0") = op;
    register void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

/* SYS_OPEN of a host file relative to QEMU's working folder; mode 1 "rb", 5 "wb". */
static inline int32_t pil_sh_open(const char *name, uint32_t mode)
{
    uint32_t blk[3] = {(uint32_t)name, mode, (uint32_t)strlen(name)};
    return (int32_t)pil_semihost(PIL_SYS_OPEN, blk);
}

/* SYS_READ / SYS_WRITE of len bytes, in pieces as a FIFO delivers them: 0, or -1 at the end
 * of the file or on an error. */
static inline int pil_sh_transfer(uint32_t op, int32_t fd, void *buf, uint32_t len)
{
    uint8_t *p = buf;
    while (len > 0u) {
        uint32_t blk[3] = {(uint32_t)fd, (uint32_t)p, len};
        uint32_t left = pil_semihost(op, blk); /* bytes not transferred */
        uint32_t done = len - left;
        if (left > len || done == 0u)
            return -1;
        p += done;
        len -= done;
    }
    return 0;
}

#endif
