/*
 * insn_probe: a QEMU TCG plugin that counts, exactly, the guest instructions
 * executed between two probe functions of the firmware-mcu image.
 *
 * Arguments (addresses from the ELF's symbol table, Thumb bit ignored):
 *   begin=0xADDR           entry of probe_begin
 *   end=0xADDR:LABEL       entry of a probe_end_* function (repeatable)
 *
 * Every instruction is counted by a per-instruction callback. When the entry
 * of the begin probe executes, the count is remembered; when the entry of an
 * end probe executes, the difference is written to the QEMU log as
 *   probe LABEL INSNS
 * (`-d plugin -D FILE` sends the log to FILE). The count includes the probes'
 * own call and return sequences; the image's `probe_end_empty` measures that
 * overhead so the report can subtract it.
 *
 * The image runs on one vCPU with interrupts off, so no exception can fall
 * between the two probes and the count is deterministic.
 *
 * Only the stable core of the plugin API is used, declared below, so that
 * no QEMU development package is needed to build this file.
 */
#include <inttypes.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---- the plugin API subset (see QEMU's include/qemu/qemu-plugin.h) ---- */
typedef uint64_t qemu_plugin_id_t;
struct qemu_plugin_tb;
struct qemu_plugin_insn;
typedef struct qemu_info_t qemu_info_t;
enum qemu_plugin_cb_flags { QEMU_PLUGIN_CB_NO_REGS = 0 };
typedef void (*qemu_plugin_vcpu_udata_cb_t)(unsigned int vcpu_index, void *userdata);
typedef void (*qemu_plugin_vcpu_tb_trans_cb_t)(qemu_plugin_id_t id, struct qemu_plugin_tb *tb);
typedef void (*qemu_plugin_udata_cb_t)(qemu_plugin_id_t id, void *userdata);
void qemu_plugin_register_vcpu_tb_trans_cb(qemu_plugin_id_t id, qemu_plugin_vcpu_tb_trans_cb_t cb);
void qemu_plugin_register_vcpu_insn_exec_cb(struct qemu_plugin_insn *insn, qemu_plugin_vcpu_udata_cb_t cb,
                                            enum qemu_plugin_cb_flags flags, void *userdata);
void qemu_plugin_register_atexit_cb(qemu_plugin_id_t id, qemu_plugin_udata_cb_t cb, void *userdata);
size_t qemu_plugin_tb_n_insns(const struct qemu_plugin_tb *tb);
struct qemu_plugin_insn *qemu_plugin_tb_get_insn(const struct qemu_plugin_tb *tb, size_t idx);
uint64_t qemu_plugin_insn_vaddr(const struct qemu_plugin_insn *insn);
void qemu_plugin_outs(const char *string);

#define EXPORT __attribute__((visibility("default")))

/* QEMU 7.x speaks plugin API version 1; 8.x and later accept 2 and up.
 * check.sh passes -DPROBE_API_VERSION to match the installed QEMU. */
#ifndef PROBE_API_VERSION
#define PROBE_API_VERSION 1
#endif
EXPORT int qemu_plugin_version = PROBE_API_VERSION;

/* ---- state ---- */
#define MAX_ENDS 32

struct end_probe {
    uint64_t addr;
    char label[48];
};

static uint64_t begin_addr = UINT64_MAX;
static struct end_probe ends[MAX_ENDS];
static size_t n_ends;
static uint64_t executed;  /* instructions executed so far */
static uint64_t started;   /* `executed` at the last begin probe */
static bool open_region;
static uint64_t samples;

static void on_insn(unsigned int vcpu, void *udata)
{
    (void)vcpu;
    (void)udata;
    executed++;
}

static void on_begin(unsigned int vcpu, void *udata)
{
    (void)vcpu;
    (void)udata;
    executed++;
    started = executed;
    open_region = true;
}

static void on_end(unsigned int vcpu, void *udata)
{
    (void)vcpu;
    const struct end_probe *e = udata;
    char line[96];
    executed++;
    if (!open_region) {
        return;
    }
    open_region = false;
    samples++;
    snprintf(line, sizeof line, "probe %s %" PRIu64 "\n", e->label, executed - started);
    qemu_plugin_outs(line);
}

static void on_trans(qemu_plugin_id_t id, struct qemu_plugin_tb *tb)
{
    (void)id;
    size_t n = qemu_plugin_tb_n_insns(tb);
    for (size_t i = 0; i < n; i++) {
        struct qemu_plugin_insn *insn = qemu_plugin_tb_get_insn(tb, i);
        uint64_t pc = qemu_plugin_insn_vaddr(insn) & ~(uint64_t)1;
        qemu_plugin_vcpu_udata_cb_t cb = on_insn;
        void *udata = NULL;
        if (pc == begin_addr) {
            cb = on_begin;
        }
        for (size_t k = 0; k < n_ends; k++) {
            if (pc == ends[k].addr) {
                cb = on_end;
                udata = &ends[k];
            }
        }
        qemu_plugin_register_vcpu_insn_exec_cb(insn, cb, QEMU_PLUGIN_CB_NO_REGS, udata);
    }
}

static void on_atexit(qemu_plugin_id_t id, void *udata)
{
    (void)id;
    (void)udata;
    char line[96];
    snprintf(line, sizeof line, "total %" PRIu64 " samples %" PRIu64 "\n", executed, samples);
    qemu_plugin_outs(line);
}

EXPORT int qemu_plugin_install(qemu_plugin_id_t id, const qemu_info_t *info, int argc, char **argv)
{
    (void)info;
    for (int i = 0; i < argc; i++) {
        const char *a = argv[i];
        if (strncmp(a, "begin=", 6) == 0) {
            begin_addr = strtoull(a + 6, NULL, 0) & ~(uint64_t)1;
        } else if (strncmp(a, "end=", 4) == 0) {
            char *rest = NULL;
            if (n_ends >= MAX_ENDS) {
                fprintf(stderr, "insn_probe: more than %d end probes\n", MAX_ENDS);
                return 1;
            }
            struct end_probe *e = &ends[n_ends];
            e->addr = strtoull(a + 4, &rest, 0) & ~(uint64_t)1;
            if (rest == NULL || *rest != ':') {
                fprintf(stderr, "insn_probe: expected end=ADDR:LABEL, got %s\n", a);
                return 1;
            }
            snprintf(e->label, sizeof e->label, "%s", rest + 1);
            n_ends++;
        } else {
            fprintf(stderr, "insn_probe: unknown argument %s\n", a);
            return 1;
        }
    }
    if (begin_addr == UINT64_MAX || n_ends == 0) {
        fprintf(stderr, "insn_probe: need begin=ADDR and at least one end=ADDR:LABEL\n");
        return 1;
    }
    qemu_plugin_register_vcpu_tb_trans_cb(id, on_trans);
    qemu_plugin_register_atexit_cb(id, on_atexit, NULL);
    return 0;
}
