/* Hardware-in-the-loop without hardware: runs the real firmware ELF in
 * simavr (ATmega328P, 16 MHz) with virtual ADXL345 / ITG-3200 / HMC5883L on
 * the TWI bus fed from a trajectory CSV, captures UART0, and sends the PC's
 * configuration frame once the board's HELLO has gone out.
 *
 *   hil_sim --firmware FW.elf --traj TRAJ.csv [--uart-in CFG.bin]
 *           [--uart-out UART.bin] [--duration S] [--absent acc|gyr|mag] [--reset-at S]
 *           [--imu ideal|published|datasheet] [--seed N] [--mag-hard X Y Z]
 *           [--mag-soft M11 .. M33] [--nack acc|gyr|mag T0 T1] [--stuck-bus CLOCKS]
 *           [--bus-timing real|simavr] [--eeprom FILE] [--quiet] [--print-gyro-sens]
 *   --bus-timing: real (default) holds each TWI step to its bit time at the
 *   programmed rate (400 kHz: 2.5 us a bit, 9 a byte); simavr = simavr's own;
 *   --imu: the chips' imperfections (imu_models.h; default published), --seed
 *   their draw; --mag-hard/--mag-soft board iron (body frame, uT), on top;
 *   --nack: that chip does not acknowledge from T0 to T1 s (simulated time);
 *   --stuck-bus: at power-on a slave holds SDA low until CLOCKS (1..9) SCL
 *   pulses clock it out; --reset-at during a read burst leaves it so too,
 *   --reset-in-read S resets at the first read burst from S s on;
 *   --eeprom: the ATmega328P's 1 KB EEPROM is read from FILE at power-on
 *   (when it exists; erased, 0xFF, otherwise) and written back at the end,
 *   so what one run stores (a calibration) is on the board at the next.
 *   --print-gyro-sens: print the drawn ITG-3200 sensitivity matrix in the body
 *   frame (JSON, row-major) and exit: the truth a gyro calibration test checks.
 *   hil_sim --bench BENCH.elf      cycle counts of the bench sections (JSON)
 *   hil_sim --chip-test            the virtual chips' registers at bus level (JSON)
 */
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "avr_eeprom.h"
#include "avr_uart.h"
#include "sim_avr.h"
#include "sim_elf.h"

#include "bench_ids.h"
#include "chip_test.h"
#include "imu_models.h"
#include "sen10724_board.h"
#include "sd_protocol.h"

#define F_CPU 16000000UL

typedef struct {
    FILE *out;
    sd_proto_parser parser;
    int hello_seen;
    unsigned long bytes_out;
    uint8_t *in;
    size_t in_len, in_pos;
    avr_cycle_count_t next_in;
    avr_irq_t *rx_irq;
} uart_ctx;

static void uart_out_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
    uart_ctx *u = param;
    uint8_t b = (uint8_t)value;
    (void)irq;
    u->bytes_out++;
    if (u->out)
        fputc(b, u->out);
    if (sd_proto_feed(&u->parser, b) && u->parser.type == SD_PT_HELLO)
        u->hello_seen = 1;
}

/* sleeping in simavr must not sleep the host: skip ahead instantly */
static void no_sleep(avr_t *avr, avr_cycle_count_t how_long)
{
    (void)avr;
    (void)how_long;
}

/* the flash word at byte address a is `out A, Rr` (1011 1AAr rrrr AAAA) */
static int is_out(const avr_t *avr, avr_flashaddr_t a, int io)
{
    uint16_t w = (uint16_t)(avr->flash[a] | (avr->flash[a + 1] << 8));
    return (w & 0xF800) == 0xB800 && ((((w >> 5) & 0x30) | (w & 0x0F)) == io);
}

/* between the two writes of a new SP: `out SPH` just executed, or `out SPL`
 * next (after the `out SREG` between them) */
static int sp_half_written(const avr_t *avr)
{
    return (avr->pc >= 2 && is_out(avr, avr->pc - 2, 0x3E)) || is_out(avr, avr->pc, 0x3D);
}

static avr_t *make_avr(const char *elf, elf_firmware_t *fw)
{
    avr_t *avr;
    int saved = dup(1), null = open("/dev/null", O_WRONLY), rc;
    memset(fw, 0, sizeof(*fw));
    /* simavr prints "Loaded ..." on stdout, which carries our JSON */
    fflush(stdout);
    dup2(null, 1);
    rc = elf_read_firmware(elf, fw);
    fflush(stdout);
    dup2(saved, 1);
    close(null);
    close(saved);
    if (rc != 0) {
        fprintf(stderr, "hil_sim: cannot read %s\n", elf);
        return NULL;
    }
    avr = avr_make_mcu_by_name("atmega328p");
    if (!avr) {
        fprintf(stderr, "hil_sim: simavr has no atmega328p\n");
        return NULL;
    }
    avr_init(avr);
    avr->log = 0;
    fw->frequency = F_CPU;
    fflush(stdout);
    saved = dup(1);
    null = open("/dev/null", O_WRONLY);
    dup2(null, 1);
    avr_load_firmware(avr, fw);
    fflush(stdout);
    dup2(saved, 1);
    close(null);
    close(saved);
    avr->frequency = F_CPU;
    avr->sleep = no_sleep;
    return avr;
}

static uint32_t find_symbol(elf_firmware_t *fw, const char *name)
{
    uint32_t i;
    for (i = 0; i < fw->symbolcount; i++)
        if (strcmp(fw->symbol[i]->symbol, name) == 0)
            return fw->symbol[i]->addr;
    return 0xFFFFFFFFu;
}

static int cmp_u32(const void *a, const void *b)
{
    uint32_t x = *(const uint32_t *)a, y = *(const uint32_t *)b;
    return x < y ? -1 : x > y;
}

#define BENCH_NAME(id, name) [id] = #name,
static const char *bench_names[BENCH_MAX_ID] = {BENCH_SECTIONS(BENCH_NAME)};

static int run_bench(const char *elf)
{
    elf_firmware_t fw;
    avr_t *avr = make_avr(elf, &fw);
    uint32_t a_begin, a_end, start[BENCH_MAX_ID] = {0};
    static uint32_t samples[BENCH_MAX_ID][256];
    int n[BENCH_MAX_ID] = {0}, seen[BENCH_MAX_ID] = {0}, id, first = 1;
    double overhead = 0;
    if (!avr)
        return 1;
    a_begin = find_symbol(&fw, "bench_begin");
    a_end = find_symbol(&fw, "bench_end");
    if (a_begin == 0xFFFFFFFFu || a_end == 0xFFFFFFFFu) {
        fprintf(stderr, "hil_sim: %s has no bench_begin/bench_end symbols\n", elf);
        return 1;
    }
    for (;;) {
        int st = avr_run(avr);
        if (st == cpu_Done || st == cpu_Crashed)
            break;
        if (avr->pc == a_begin) {
            id = avr->data[24];
            if (id < BENCH_MAX_ID)
                start[id] = (uint32_t)avr->cycle;
        } else if (avr->pc == a_end) {
            id = avr->data[24];
            /* the first run of a section is skipped (filter initialisation) */
            if (id < BENCH_MAX_ID && seen[id]++ && n[id] < 256)
                samples[id][n[id]++] = (uint32_t)avr->cycle - start[id];
            else if (id == 0 && n[0] < 256)
                samples[0][n[0]++] = (uint32_t)avr->cycle - start[0];
        }
        if (avr->cycle > 200000000ULL) {
            fprintf(stderr,
                    "hil_sim: bench did not finish (pc 0x%x, state %d, sections seen %d %d %d)\n",
                    avr->pc, avr->state, seen[1], seen[2], seen[3]);
            return 1;
        }
    }
    if (n[0])
        overhead = samples[0][0];
    printf("{\"f_cpu\": %lu, \"overhead\": %.0f, \"sections\": {", F_CPU, overhead);
    for (id = 1; id < BENCH_MAX_ID; id++) {
        uint32_t *s = samples[id];
        if (!n[id] || !bench_names[id])
            continue;
        qsort(s, (size_t)n[id], sizeof(uint32_t), cmp_u32);
        printf("%s\"%s\": {\"n\": %d, \"min\": %.0f, \"median\": %.0f, \"max\": %.0f}",
               first ? "" : ", ", bench_names[id], n[id], s[0] - overhead, s[n[id] / 2] - overhead,
               s[n[id] - 1] - overhead);
        first = 0;
    }
    printf("}}\n");
    return 0;
}

static uint8_t *read_file(const char *path, size_t *len)
{
    FILE *f = fopen(path, "rb");
    uint8_t *buf;
    long n;
    if (!f)
        return NULL;
    fseek(f, 0, SEEK_END);
    n = ftell(f);
    fseek(f, 0, SEEK_SET);
    buf = malloc(n > 0 ? (size_t)n : 1);
    *len = fread(buf, 1, (size_t)(n > 0 ? n : 0), f);
    fclose(f);
    return buf;
}

#define EE_SIZE 1024 /* ATmega328P */

/* The EEPROM from FILE (save 0: a missing file leaves it erased; one of
 * another size is refused) or into it (save 1). Returns 0, or -1 with a
 * message. */
static int eeprom_io(avr_t *avr, const char *path, int save)
{
    static uint8_t buf[EE_SIZE];
    avr_eeprom_desc_t d = {buf, 0, EE_SIZE};
    FILE *f;
    size_t n;
    if (save) {
        /* with d.ee NULL, simavr's GET points it at its EEPROM (the ioctl's
         * return value is the dispatcher's "not handled" either way) */
        avr_eeprom_desc_t g = {NULL, 0, EE_SIZE};
        avr_ioctl(avr, AVR_IOCTL_EEPROM_GET, &g);
        if (!g.ee || !(f = fopen(path, "wb")) || fwrite(g.ee, 1, EE_SIZE, f) != EE_SIZE ||
            fclose(f) != 0) {
            fprintf(stderr, "hil_sim: cannot write the EEPROM to %s\n", path);
            return -1;
        }
        return 0;
    }
    if (!(f = fopen(path, "rb")))
        return 0; /* a new board: erased */
    n = fread(buf, 1, EE_SIZE, f);
    if (n != EE_SIZE || fgetc(f) != EOF) {
        fclose(f);
        fprintf(stderr, "hil_sim: %s is not a %d-byte EEPROM image\n", path, EE_SIZE);
        return -1;
    }
    fclose(f);
    avr_ioctl(avr, AVR_IOCTL_EEPROM_SET, &d);
    {
        avr_eeprom_desc_t g = {NULL, 0, EE_SIZE}; /* loaded? (see above) */
        avr_ioctl(avr, AVR_IOCTL_EEPROM_GET, &g);
        n = g.ee && !memcmp(g.ee, buf, EE_SIZE);
    }
    if (!n) {
        fprintf(stderr, "hil_sim: cannot load the EEPROM from %s\n", path);
        return -1;
    }
    return 0;
}

static int chip_index(const char *w)
{
    return !strcmp(w, "acc") ? 0 : !strcmp(w, "gyr") ? 1 : !strcmp(w, "mag") ? 2 : -1;
}

static void usage(void)
{
    fprintf(stderr,
            "usage: hil_sim --firmware FW.elf --traj TRAJ.csv [--uart-in CFG.bin] "
            "[--uart-out UART.bin] [--duration S] [--absent acc|gyr|mag] [--reset-at S] "
            "[--reset-in-read S]\n"
            "               [--imu ideal|published|datasheet] [--seed N] [--mag-hard X Y Z]\n"
            "               [--mag-soft M11..M33] [--nack acc|gyr|mag T0 T1] [--stuck-bus CLOCKS] "
            "[--eeprom FILE] [--quiet] [--print-gyro-sens]\n"
            "       hil_sim --bench BENCH.elf\n");
}

int main(int argc, char **argv)
{
    const char *elf = NULL, *traj_path = NULL, *uin = NULL, *uout = NULL, *ee_path = NULL;
    double duration = -1, reset_at = -1;
    int quiet = 0, print_sens = 0, i, k, absent[3] = {0, 0, 0}, stuck = 0, have_hard = 0,
        have_soft = 0;
    const char *preset = "published";
    int real_timing = 1, reset_in_read = 0;
    unsigned long long seed = 1;
    double hard[3], soft[9], nack[3][2] = {{-1, -1}, {-1, -1}, {-1, -1}};
    imu_imperf im;
    elf_firmware_t fw;
    traj_t tr;
    imu_bus bus;
    uart_ctx u;
    avr_t *avr;
    uint32_t flags = 0;
    avr_cycle_count_t end, char_cycles = F_CPU * 10 / 115200 + 20;
    clock_t c0 = clock();

    for (i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--bench") && i + 1 < argc)
            return run_bench(argv[++i]);
        else if (!strcmp(argv[i], "--chip-test")) {
            avr_t *a = avr_make_mcu_by_name("atmega328p");
            if (!a)
                return 2;
            avr_init(a);
            return chip_test(a);
        } else if (!strcmp(argv[i], "--firmware") && i + 1 < argc)
            elf = argv[++i];
        else if (!strcmp(argv[i], "--traj") && i + 1 < argc)
            traj_path = argv[++i];
        else if (!strcmp(argv[i], "--uart-in") && i + 1 < argc)
            uin = argv[++i];
        else if (!strcmp(argv[i], "--uart-out") && i + 1 < argc)
            uout = argv[++i];
        else if (!strcmp(argv[i], "--duration") && i + 1 < argc)
            duration = atof(argv[++i]);
        else if (!strcmp(argv[i], "--quiet"))
            quiet = 1;
        else if (!strcmp(argv[i], "--print-gyro-sens"))
            print_sens = 1;
        else if (!strcmp(argv[i], "--eeprom") && i + 1 < argc)
            ee_path = argv[++i];
        else if (!strcmp(argv[i], "--reset-at") && i + 1 < argc)
            reset_at = atof(argv[++i]);
        else if (!strcmp(argv[i], "--reset-in-read") && i + 1 < argc) {
            reset_at = atof(argv[++i]);
            reset_in_read = 1;
        } else if (!strcmp(argv[i], "--absent") && i + 1 < argc) {
            if ((k = chip_index(argv[++i])) < 0) {
                usage();
                return 2;
            }
            absent[k] = 1;
        } else if (!strcmp(argv[i], "--nack") && i + 3 < argc) {
            if ((k = chip_index(argv[++i])) < 0) {
                usage();
                return 2;
            }
            nack[k][0] = atof(argv[++i]);
            nack[k][1] = atof(argv[++i]);
        } else if (!strcmp(argv[i], "--imu") && i + 1 < argc)
            preset = argv[++i];
        else if (!strcmp(argv[i], "--seed") && i + 1 < argc)
            seed = strtoull(argv[++i], NULL, 10);
        else if (!strcmp(argv[i], "--bus-timing") && i + 1 < argc) {
            const char *w = argv[++i];
            if (strcmp(w, "real") && strcmp(w, "simavr")) {
                usage();
                return 2;
            }
            real_timing = !strcmp(w, "real");
        } else if (!strcmp(argv[i], "--stuck-bus") && i + 1 < argc)
            stuck = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--mag-hard") && i + 3 < argc) {
            for (k = 0; k < 3; k++)
                hard[k] = atof(argv[++i]);
            have_hard = 1;
        } else if (!strcmp(argv[i], "--mag-soft") && i + 9 < argc) {
            for (k = 0; k < 9; k++)
                soft[k] = atof(argv[++i]);
            have_soft = 1;
        } else {
            usage();
            return 2;
        }
    }
    if (!print_sens && (!elf || !traj_path)) {
        usage();
        return 2;
    }
    if (imu_imperf_preset(&im, preset, seed) != 0) {
        fprintf(stderr, "hil_sim: unknown --imu preset %s (ideal, published, datasheet)\n", preset);
        return 2;
    }
    if (print_sens) {
        /* the truth a gyro calibration is checked against (tests only): the
         * ITG-3200's sensitivity matrix in the body frame, M S M^T, row-major */
        printf("[");
        for (i = 0; i < 9; i++) {
            double v = 0;
            for (k = 0; k < 9; k++)
                v += MOUNT_GYR[i / 3][k / 3] * im.gyr_s[k / 3][k % 3] * MOUNT_GYR[i % 3][k % 3];
            printf("%s%.9g", i ? ", " : "", v);
        }
        printf("]\n");
        return 0;
    }
    if (stuck < 0 || stuck > 9) {
        fprintf(stderr, "hil_sim: --stuck-bus takes 1..9 clocks\n");
        return 2;
    }
    for (k = 0; k < 3; k++) {
        if (have_hard)
            im.mag_hard[k] = hard[k];
        if (have_soft)
            for (int j = 0; j < 3; j++)
                im.mag_soft[k][j] = soft[3 * k + j];
    }
    if (traj_load(&tr, traj_path) != 0)
        return 2;
    if (duration < 0)
        duration = tr.t[tr.n - 1] - tr.t[0];
    avr = make_avr(elf, &fw);
    if (!avr)
        return 2;

    memset(&u, 0, sizeof(u));
    sd_proto_parser_init(&u.parser);
    if (uout && !(u.out = fopen(uout, "wb"))) {
        fprintf(stderr, "hil_sim: cannot write %s\n", uout);
        return 2;
    }
    if (uin && !(u.in = read_file(uin, &u.in_len))) {
        fprintf(stderr, "hil_sim: cannot read %s\n", uin);
        return 2;
    }
    if (ee_path && eeprom_io(avr, ee_path, 0) != 0)
        return 2;
    /* UART0: capture output, no console echo */
    avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
    flags &= ~AVR_UART_FLAG_STDIO;
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT),
                            uart_out_hook, &u);
    u.rx_irq = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
    imu_bus_init(&bus, avr, &tr, &im);
    for (i = 0; i < 3; i++) {
        bus.chips[i].absent = absent[i];
        bus.chips[i].nack_t0 = nack[i][0];
        bus.chips[i].nack_t1 = nack[i][1];
    }
    bus.real_timing = real_timing;
    if (stuck)
        imu_bus_stick(&bus, stuck);

    end = (avr_cycle_count_t)(duration * F_CPU);
    uint16_t sp_min = 0xFFFF;
    uint32_t pc_min = 0;
    avr_cycle_count_t awake = 0, awake_from = 0;
    while (avr->cycle < end) {
        avr_cycle_count_t c_before = avr->cycle;
        int running = avr->state == cpu_Running;
        int st = avr_run(avr);
        /* CPU time (not asleep), from the first second on: the loop's whole
         * per-sample cost, bus waits and interrupts included */
        if (running && c_before >= F_CPU) {
            if (!awake_from)
                awake_from = c_before;
            awake += avr->cycle - c_before;
        }
        uint16_t sp = (uint16_t)(avr->data[R_SPL] | (avr->data[R_SPH] << 8));
        imu_bus_poll(&bus);
        /* stack high-water mark, and where; not between the two writes of a
         * new SP (out SPH, out SREG, out SPL, as __prologue_saves__ does):
         * there SP reads the new high byte with the old low one, up to 255 B
         * too low */
        if (sp < sp_min && !sp_half_written(avr)) {
            sp_min = sp;
            pc_min = avr->pc;
        }
        if (st == cpu_Done || st == cpu_Crashed) {
            fprintf(stderr, "hil_sim: firmware stopped (%s) at %.6f s\n",
                    st == cpu_Crashed ? "crashed" : "done", (double)avr->cycle / F_CPU);
            break;
        }
        /* a reset (the Uno's DTR, a brown-out): RAM and registers go, EEPROM
         * stays; the PC's bytes are not sent again */
        if (reset_at >= 0 && avr->cycle >= (avr_cycle_count_t)(reset_at * F_CPU) &&
            (!reset_in_read || bus.chips[0].reading || bus.chips[1].reading ||
             bus.chips[2].reading)) {
            avr_reset(avr);
            {
                const char *held = imu_bus_mcu_reset(&bus);
                if (held && !quiet)
                    fprintf(stderr, "hil_sim: reset at %.6f s in a read burst: %s holds SDA low\n",
                            (double)avr->cycle / F_CPU, held);
                stuck = stuck || held;
            }
            reset_at = -1;
            u.hello_seen = 0;
            u.in_pos = u.in_len;
        }
        /* the PC's bytes, one character time apart, after HELLO */
        if (u.hello_seen && u.in_pos < u.in_len && avr->cycle >= u.next_in) {
            avr_raise_irq(u.rx_irq, u.in[u.in_pos++]);
            u.next_in = avr->cycle + char_cycles;
        }
    }
    if (u.out)
        fclose(u.out);
    if (ee_path && eeprom_io(avr, ee_path, 1) != 0)
        return 2;
    if (!quiet) {
        double wall = (double)(clock() - c0) / CLOCKS_PER_SEC;
        /* RAM ends at 0x8FF; static data from 0x100 up to __heap_start */
        unsigned stack = 0x8FFu - sp_min;
        fprintf(stderr,
                "hil_sim: %.3f s simulated in %.2f s, %lu UART bytes, config %s; "
                "stack peak %u B (RAM free at the peak %d B, pc 0x%x); "
                "I2C reads acc %u gyr %u mag %u, saturated %u/%u/%u\n",
                (double)avr->cycle / F_CPU, wall, u.bytes_out,
                !u.in ? "none" : (u.in_pos == u.in_len ? "sent" : "NOT sent"), stack,
                (int)sp_min + 1 - (int)(0x100 + fw.datasize + fw.bsssize), pc_min,
                bus.chips[0].reads, bus.chips[1].reads, bus.chips[2].reads, bus.chips[0].saturated,
                bus.chips[1].saturated, bus.chips[2].saturated);
        /* the bus at its real 400 kHz (2.5 us a bit, 9 a byte) against
         * simavr's TWI, which moves a byte in a few cycles */
        fprintf(
            stderr,
            "hil_sim: I2C %llu transfers, %llu bytes, %llu bit times = %.1f ms at 400 kHz "
            "(simulated %.1f ms, %s timing, CPU held %.1f ms); imu %s seed %llu; stuck bus %s\n",
            (unsigned long long)bus.transfers, (unsigned long long)bus.bytes,
            (unsigned long long)bus.bits, bus.bits * 2.5e-3, bus.sim_cycles * 1e3 / F_CPU,
            real_timing ? "real" : "simavr", bus.held_cycles * 1e3 / F_CPU, preset, seed,
            !stuck ? "none" : (bus.stuck ? "NEVER cleared" : "cleared"));
        if (awake_from && avr->cycle > awake_from)
            fprintf(stderr, "hil_sim: CPU awake %.2f %% of the time after the first second\n",
                    100.0 * (double)awake / (double)(avr->cycle - awake_from));
        if (stuck && !bus.stuck && bus.stuck_cleared_cycle)
            fprintf(stderr, "hil_sim: stuck bus cleared at %.6f s\n",
                    (double)bus.stuck_cleared_cycle / F_CPU);
    }
    return 0;
}
