/* QEMU TCG plugin: exact guest instruction counts between WCET marker calls.
 *
 * Usage: qemu-system-arm ... -plugin libinsn_count.so,elf=prog.elf,out=regions.txt
 *        [,refill=P][,ws=W]
 *
 * Every symbol bc_mark_<r>_begin / bc_mark_<r>_end in the ELF symbol table defines a
 * region r. The count of one region instance is the number of instructions executed
 * from the first instruction of bc_mark_<r>_begin (included) to the first instruction
 * of bc_mark_<r>_end (excluded), so it covers the begin marker's return, the measured
 * code and the call of the end marker. Regions may nest; the same region may not. A
 * region named "hold" is time the device does not spend (the PIL's lock-step exchange,
 * with the firmware's clock stopped): every region open around it is counted without it.
 * Output: one line per region instance,
 *   "<region> <instructions> <seq> <cycles> <taken branches>"
 * where seq counts the instances of that region from 0 and cycles are the Cortex-M4
 * cycle model's (m4_cycles.h: TRM instruction classes; P = taken-branch refill, 1..3,
 * default 3; W = flash wait states, default 0). The count of taken branches gives the
 * cycles for any other refill: cycles + (P' - P) * taken.
 *
 * Counting: an inline add of 1 on every translated instruction (exact even when a
 * block is left early), except marker instructions, which count in their callback; the
 * same for the static cycles of each instruction. A taken branch is seen when a block
 * starts elsewhere than where the previous block, which ended in a branch, would have
 * fallen through: its refill (P + W) is added at the start of the target block.
 * One vCPU is assumed (Cortex-M). With -icount the counts are the same on code that does
 * no MMIO (checked on the WCET corpus: docs/firmware.md); an MMIO access under -icount
 * can make QEMU execute the start of a block twice. */
#include <elf.h>
#include <inttypes.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "qemu_plugin_v1.h"
#include "m4_cycles.h"

QEMU_PLUGIN_EXPORT int qemu_plugin_version = QEMU_PLUGIN_VERSION;

#define MAX_REGIONS 32
#define NAME_LEN 48

typedef struct {
    char name[NAME_LEN];
    uint64_t addr[2];   /* [0] begin, [1] end marker entry, Thumb bit cleared */
    int have[2];
    uint64_t start;     /* counter at the begin marker */
    uint64_t start_cyc; /* cycle counter at the begin marker */
    uint64_t start_taken;
    int open;
    uint64_t seq;
} region_t;

typedef struct {
    int region;
    int is_end;
    unsigned cycles;   /* static cycles of the marker instruction */
} mark_t;

static region_t regions[MAX_REGIONS];
static mark_t marks[MAX_REGIONS][2];
static int n_regions;
static uint64_t insn_counter;
static uint64_t cycle_counter;
static uint64_t taken_counter;   /* taken branches (refills) */
static unsigned refill = 3u;     /* P: taken-branch refill (cycles) */
static unsigned flash_ws;        /* W: flash wait states */

/* Per translated block: where it starts, where it falls through, how it ends. */
typedef struct {
    uint64_t start, fallthrough;
    int ends_branch;
} tb_info_t;
static const tb_info_t *prev_tb;
static uint64_t n_records;
static uint64_t n_unmatched;
static FILE *out;

static int region_index(const char *name, size_t len) {
    int i;
    if (len == 0 || len >= NAME_LEN) {
        return -1;
    }
    for (i = 0; i < n_regions; i++) {
        if (strlen(regions[i].name) == len && memcmp(regions[i].name, name, len) == 0) {
            return i;
        }
    }
    if (n_regions == MAX_REGIONS) {
        return -1;
    }
    memcpy(regions[n_regions].name, name, len);
    regions[n_regions].name[len] = '\0';
    return n_regions++;
}

/* Reads the ELF32 symbol table and collects bc_mark_<r>_{begin,end}. */
static int load_marks(const char *path) {
    FILE *f = fopen(path, "rb");
    long size;
    unsigned char *buf;
    const Elf32_Ehdr *eh;
    const Elf32_Shdr *sh;
    int i, ok = -1;
    if (!f) {
        return -1;
    }
    fseek(f, 0, SEEK_END);
    size = ftell(f);
    fseek(f, 0, SEEK_SET);
    buf = malloc((size_t)size);
    if (!buf || fread(buf, 1, (size_t)size, f) != (size_t)size) {
        fclose(f);
        free(buf);
        return -1;
    }
    fclose(f);
    eh = (const Elf32_Ehdr *)buf;
    if (size < (long)sizeof *eh || memcmp(eh->e_ident, ELFMAG, SELFMAG) != 0 ||
        eh->e_ident[EI_CLASS] != ELFCLASS32 ||
        eh->e_shoff + (uint64_t)eh->e_shnum * sizeof(Elf32_Shdr) > (uint64_t)size) {
        free(buf);
        return -1;
    }
    sh = (const Elf32_Shdr *)(buf + eh->e_shoff);
    for (i = 0; i < eh->e_shnum; i++) {
        const Elf32_Shdr *st = &sh[i], *ss;
        const Elf32_Sym *sym;
        size_t j, n;
        if (st->sh_type != SHT_SYMTAB || st->sh_link >= eh->e_shnum) {
            continue;
        }
        ss = &sh[st->sh_link];
        if (st->sh_offset + (uint64_t)st->sh_size > (uint64_t)size ||
            ss->sh_offset + (uint64_t)ss->sh_size > (uint64_t)size) {
            break;
        }
        sym = (const Elf32_Sym *)(buf + st->sh_offset);
        n = st->sh_size / sizeof(Elf32_Sym);
        for (j = 0; j < n; j++) {
            const char *name;
            size_t len;
            int is_end, r;
            if (ELF32_ST_TYPE(sym[j].st_info) != STT_FUNC || sym[j].st_name >= ss->sh_size) {
                continue;
            }
            name = (const char *)buf + ss->sh_offset + sym[j].st_name;
            len = strnlen(name, ss->sh_size - sym[j].st_name);
            if (len <= 8 || strncmp(name, "bc_mark_", 8) != 0) {
                continue;
            }
            if (len > 14 && strcmp(name + len - 6, "_begin") == 0) {
                is_end = 0;
                r = region_index(name + 8, len - 14);
            } else if (len > 12 && strcmp(name + len - 4, "_end") == 0) {
                is_end = 1;
                r = region_index(name + 8, len - 12);
            } else {
                continue;
            }
            if (r < 0) {
                continue;
            }
            regions[r].addr[is_end] = sym[j].st_value & ~(uint64_t)1u;
            regions[r].have[is_end] = 1;
        }
        ok = 0;
        break;
    }
    free(buf);
    return ok;
}

static void on_mark(unsigned int vcpu, void *udata) {
    const mark_t *m = udata;
    region_t *r = &regions[m->region];
    int i;
    (void)vcpu;
    if (!m->is_end) {
        r->start = insn_counter;
        r->start_cyc = cycle_counter;
        r->start_taken = taken_counter;
        r->open = 1;
    } else if (r->open) {
        uint64_t di = insn_counter - r->start, dc = cycle_counter - r->start_cyc,
                 dt = taken_counter - r->start_taken;
        fprintf(out, "%s %" PRIu64 " %" PRIu64 " %" PRIu64 " %" PRIu64 "\n", r->name, di,
                r->seq, dc, dt);
        r->seq++;
        r->open = 0;
        n_records++;
        if (strcmp(r->name, "hold") == 0) {
            /* Not the device's time: the regions open around it start later by as much. */
            for (i = 0; i < n_regions; i++) {
                if (regions[i].open) {
                    regions[i].start += di;
                    regions[i].start_cyc += dc;
                    regions[i].start_taken += dt;
                }
            }
        }
    } else {
        n_unmatched++;
    }
    insn_counter++;  /* the marker instruction itself */
    cycle_counter += m->cycles;
}

static void on_tb_exec(unsigned int vcpu, void *udata) {
    const tb_info_t *t = udata;
    (void)vcpu;
    if (prev_tb && prev_tb->ends_branch && t->start != prev_tb->fallthrough) {
        cycle_counter += refill + flash_ws;
        taken_counter++;
    }
    prev_tb = t;
}

static void on_tb_trans(qemu_plugin_id_t id, struct qemu_plugin_tb *tb) {
    size_t i, n = qemu_plugin_tb_n_insns(tb);
    tb_info_t *t = malloc(sizeof *t);   /* lives as long as the translation */
    int prev_ldst = 0;
    (void)id;
    if (!t) return;
    t->start = qemu_plugin_tb_vaddr(tb);
    t->fallthrough = t->start;
    t->ends_branch = 0;
    qemu_plugin_register_vcpu_tb_exec_cb(tb, on_tb_exec, QEMU_PLUGIN_CB_NO_REGS, t);
    for (i = 0; i < n; i++) {
        struct qemu_plugin_insn *insn = qemu_plugin_tb_get_insn(tb, i);
        uint64_t pc = qemu_plugin_insn_vaddr(insn);
        size_t size = qemu_plugin_insn_size(insn);
        m4_insn_t c = m4_classify(qemu_plugin_insn_data(insn), size, prev_ldst);
        unsigned cyc = c.cycles + (c.literal ? flash_ws : 0u);
        int r, e, hit = 0;
        prev_ldst = c.ldst_single;
        t->fallthrough = pc + size;
        t->ends_branch = c.branch != M4_BR_NONE;
        for (r = 0; r < n_regions && !hit; r++) {
            for (e = 0; e < 2; e++) {
                if (regions[r].have[e] && regions[r].addr[e] == pc) {
                    marks[r][e].cycles = cyc;
                    qemu_plugin_register_vcpu_insn_exec_cb(insn, on_mark, QEMU_PLUGIN_CB_NO_REGS,
                                                           &marks[r][e]);
                    hit = 1;
                    break;
                }
            }
        }
        if (!hit) {
            qemu_plugin_register_vcpu_insn_exec_inline(insn, QEMU_PLUGIN_INLINE_ADD_U64,
                                                       &insn_counter, 1);
            qemu_plugin_register_vcpu_insn_exec_inline(insn, QEMU_PLUGIN_INLINE_ADD_U64,
                                                       &cycle_counter, cyc);
        }
    }
}

static void on_plugin_exit(qemu_plugin_id_t id, void *udata) {
    char msg[160];
    (void)id;
    (void)udata;
    if (out) {
        fflush(out);
        if (out != stdout) {
            fclose(out);
        }
        out = NULL;
    }
    snprintf(msg, sizeof msg, "insn_count: %" PRIu64 " instructions, %" PRIu64
             " cycles, %" PRIu64 " region records, %" PRIu64 " unmatched end markers\n",
             insn_counter, cycle_counter, n_records, n_unmatched);
    qemu_plugin_outs(msg);
}

QEMU_PLUGIN_EXPORT int qemu_plugin_install(qemu_plugin_id_t id, const qemu_info_t *info,
                                           int argc, char **argv) {
    const char *elf = NULL, *out_path = NULL;
    int i, r;
    (void)info;
    for (i = 0; i < argc; i++) {
        /* Accept both "-plugin lib.so,elf=X" and the older "arg=elf=X" spelling. */
        const char *a = strncmp(argv[i], "arg=", 4) == 0 ? argv[i] + 4 : argv[i];
        if (strncmp(a, "elf=", 4) == 0) {
            elf = a + 4;
        } else if (strncmp(a, "out=", 4) == 0) {
            out_path = a + 4;
        } else if (strncmp(a, "refill=", 7) == 0 && a[7] >= '1' && a[7] <= '3' && !a[8]) {
            refill = (unsigned)(a[7] - '0');
        } else if (strncmp(a, "ws=", 3) == 0 && a[3] >= '0' && a[3] <= '9' && !a[4]) {
            flash_ws = (unsigned)(a[3] - '0');
        } else {
            fprintf(stderr, "insn_count: unknown argument '%s'\n", a);
            return -1;
        }
    }
    if (!elf || !out_path) {
        fprintf(stderr, "insn_count: usage: -plugin libinsn_count.so,elf=PROG.elf,out=FILE"
                "[,refill=1..3][,ws=0..9]\n");
        return -1;
    }
    if (load_marks(elf) != 0) {
        fprintf(stderr, "insn_count: cannot read the ELF32 symbol table of '%s'\n", elf);
        return -1;
    }
    for (r = 0; r < n_regions; r++) {
        marks[r][0].region = marks[r][1].region = r;
        marks[r][0].is_end = 0;
        marks[r][1].is_end = 1;
        if (!regions[r].have[0] || !regions[r].have[1]) {
            fprintf(stderr, "insn_count: region '%s' lacks its %s marker; ignored\n",
                    regions[r].name, regions[r].have[0] ? "end" : "begin");
            regions[r].have[0] = regions[r].have[1] = 0;
        }
    }
    out = strcmp(out_path, "-") == 0 ? stdout : fopen(out_path, "w");
    if (!out) {
        fprintf(stderr, "insn_count: cannot open '%s'\n", out_path);
        return -1;
    }
    qemu_plugin_register_vcpu_tb_trans_cb(id, on_tb_trans);
    qemu_plugin_register_atexit_cb(id, on_plugin_exit, NULL);
    return 0;
}
