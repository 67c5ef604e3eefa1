/* QEMU TCG plugin: counts the guest instructions executed between two marker functions
 * (runtime/qemu.py builds it on first use with the host C compiler: count_instructions).
 * With marks=A:B:...  instead of begin=/end= it logs "m <index> <count>" at every entry of
 * any of up to 8 marker addresses (the PIL firmware's stages: sbtwr.target.pil_profile),
 * buffered (the lines reach the file when QEMU exits), counting per translated block
 * (per_insn=1: per instruction, slower; the tests compare the two).
 *
 * ABI of QEMU 7.2's public plugin API (QEMU_PLUGIN_VERSION 1).
 * Debian ships no qemu-plugin.h, so the few declarations used are repeated here.
 * Every instruction gets an inline "counter += 1" (no helper call, fast); the
 * first instruction of each marker additionally gets a callback that snapshots
 * the counter.  Inline op and callback are emitted in the same order for both
 * markers, so (end snapshot - begin snapshot) is the number of instructions in
 * [begin entry, end entry) regardless of that order.
 */
#include <inttypes.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define QEMU_PLUGIN_EXPORT __attribute__((visibility("default")))
typedef uint64_t qemu_plugin_id_t;
typedef struct qemu_info_t {
    const char *target_name;
    struct { int min; int cur; } version;
    bool system_emulation;
    union { struct { int smp_vcpus; int max_vcpus; } system; };
} qemu_info_t;
struct qemu_plugin_tb;
struct qemu_plugin_insn;
enum qemu_plugin_cb_flags { QEMU_PLUGIN_CB_NO_REGS, QEMU_PLUGIN_CB_R_REGS, QEMU_PLUGIN_CB_RW_REGS };
enum qemu_plugin_op { QEMU_PLUGIN_INLINE_ADD_U64 };
typedef void (*qemu_plugin_vcpu_tb_trans_cb_t)(qemu_plugin_id_t id, struct qemu_plugin_tb *tb);
typedef void (*qemu_plugin_vcpu_udata_cb_t)(unsigned int vcpu_index, void *userdata);
void qemu_plugin_register_vcpu_tb_trans_cb(qemu_plugin_id_t id, qemu_plugin_vcpu_tb_trans_cb_t cb);
size_t qemu_plugin_tb_n_insns(const struct qemu_plugin_tb *tb);
struct qemu_plugin_insn *qemu_plugin_tb_get_insn(const struct qemu_plugin_tb *tb, size_t idx);
uint64_t qemu_plugin_insn_vaddr(const struct qemu_plugin_insn *insn);
void qemu_plugin_register_vcpu_insn_exec_cb(struct qemu_plugin_insn *insn,
                                            qemu_plugin_vcpu_udata_cb_t cb,
                                            enum qemu_plugin_cb_flags flags, void *userdata);
void qemu_plugin_register_vcpu_tb_exec_inline(struct qemu_plugin_tb *tb, enum qemu_plugin_op op,
                                              void *ptr, uint64_t imm);
void qemu_plugin_register_vcpu_insn_exec_inline(struct qemu_plugin_insn *insn,
                                                enum qemu_plugin_op op, void *ptr, uint64_t imm);

QEMU_PLUGIN_EXPORT int qemu_plugin_version = 1;

static uint64_t insn_count;           /* all guest instructions executed so far */
static uint64_t begin_addr, end_addr; /* marker entry points */
static uint64_t start_mark;
static bool armed;
static FILE *out;
#define MAX_MARKS 8
static uint64_t mark_addr[MAX_MARKS];
static uintptr_t n_marks;
static bool per_insn; /* marks mode: count per instruction (exact everywhere), not per block */

static void on_mark(unsigned int vcpu, void *udata)
{
    (void)vcpu;
    fprintf(out, "m %u %" PRIu64 "\n", (unsigned)(uintptr_t)udata, insn_count);
}

static void on_begin(unsigned int vcpu, void *udata)
{
    (void)vcpu; (void)udata;
    if (armed) {
        fputs("error begin marker reached again before end marker\n", out);
        fflush(out);
        return;
    }
    armed = true;
    start_mark = insn_count;
}

static void on_end(unsigned int vcpu, void *udata)
{
    (void)vcpu; (void)udata;
    if (!armed) {
        fputs("error end marker reached before begin marker\n", out);
        fflush(out);
        return;
    }
    armed = false;
    fprintf(out, "interval %" PRIu64 "\n", insn_count - start_mark);
    fflush(out); /* written at once: no reliance on QEMU running plugin atexit hooks */
}

static void tb_trans(qemu_plugin_id_t id, struct qemu_plugin_tb *tb)
{
    (void)id;
    size_t n = qemu_plugin_tb_n_insns(tb);
    if (n_marks && !per_insn) {
        /* One add per translated block at its entry: a marker (the target of a call) starts
         * its block, so a snapshot there counts every instruction before the marker plus the
         * marker's own block; markers of equal length make every difference exact. (A block
         * left early by an exception would count in full: none is, between the markers.) */
        qemu_plugin_register_vcpu_tb_exec_inline(tb, QEMU_PLUGIN_INLINE_ADD_U64, &insn_count, n);
        for (size_t i = 0; i < n; i++) {
            struct qemu_plugin_insn *insn = qemu_plugin_tb_get_insn(tb, i);
            uint64_t va = qemu_plugin_insn_vaddr(insn);
            for (uintptr_t m = 0; m < n_marks; m++) {
                if (va == mark_addr[m]) {
                    qemu_plugin_register_vcpu_insn_exec_cb(insn, on_mark,
                                                           QEMU_PLUGIN_CB_NO_REGS, (void *)m);
                }
            }
        }
        return;
    }
    for (size_t i = 0; i < n; i++) {
        struct qemu_plugin_insn *insn = qemu_plugin_tb_get_insn(tb, i);
        qemu_plugin_register_vcpu_insn_exec_inline(insn, QEMU_PLUGIN_INLINE_ADD_U64,
                                                   &insn_count, 1);
        uint64_t va = qemu_plugin_insn_vaddr(insn);
        for (uintptr_t m = 0; m < n_marks; m++) {
            if (va == mark_addr[m]) {
                qemu_plugin_register_vcpu_insn_exec_cb(insn, on_mark, QEMU_PLUGIN_CB_NO_REGS,
                                                       (void *)m);
            }
        }
        if (n_marks) {
            continue;
        }
        if (va == begin_addr) {
            qemu_plugin_register_vcpu_insn_exec_cb(insn, on_begin, QEMU_PLUGIN_CB_NO_REGS, NULL);
        } else if (va == end_addr) {
            qemu_plugin_register_vcpu_insn_exec_cb(insn, on_end, QEMU_PLUGIN_CB_NO_REGS, NULL);
        }
    }
}

QEMU_PLUGIN_EXPORT int qemu_plugin_install(qemu_plugin_id_t id, const qemu_info_t *info,
                                           int argc, char **argv)
{
    const char *path = NULL;
    bool have_begin = false, have_end = false;
    (void)info;
    for (int i = 0; i < argc; i++) {
        if (strncmp(argv[i], "begin=", 6) == 0) {
            begin_addr = strtoull(argv[i] + 6, NULL, 0);
            have_begin = true;
        } else if (strncmp(argv[i], "end=", 4) == 0) {
            end_addr = strtoull(argv[i] + 4, NULL, 0);
            have_end = true;
        } else if (strncmp(argv[i], "marks=", 6) == 0) {
            char *p = argv[i] + 6;
            while (*p && n_marks < MAX_MARKS) {
                mark_addr[n_marks++] = strtoull(p, &p, 0);
                if (*p == ':') {
                    p++;
                }
            }
            have_begin = have_end = true;
        } else if (strcmp(argv[i], "per_insn=1") == 0) {
            per_insn = true;
        } else if (strncmp(argv[i], "out=", 4) == 0) {
            path = argv[i] + 4;
        } else {
            fprintf(stderr, "sbtwr_icount: unknown argument %s\n", argv[i]);
            return -1;
        }
    }
    if (!path || !have_begin || !have_end) {
        fprintf(stderr, "sbtwr_icount: need begin= and end= (or marks=), out=\n");
        return -1;
    }
    out = fopen(path, "w");
    if (!out) { perror(path); return -1; }
    if (n_marks) {
        setvbuf(out, NULL, _IOFBF, 1 << 20);
    }
    fprintf(out, "ready begin=0x%" PRIx64 " end=0x%" PRIx64 "\n", begin_addr, end_addr);
    fflush(out);
    qemu_plugin_register_vcpu_tb_trans_cb(id, tb_trans);
    return 0;
}
