/*
 * tr_harness - runs the teachrepeat_nav ELF on a simulated ATmega2560
 * (libsimavr, 16 MHz), with UART0 on a pseudo-terminal and a line-based
 * control channel on stdin/stdout. Protocol: firmware/README.md "Harness".
 *
 *   tr_harness [--speed S] [--paused] [--lockstep] [--pty-file PATH] firmware.elf
 *
 *   --speed S    simulated seconds per wall second (default 1.0 = real time;
 *                0 = as fast as the host allows)
 *   --paused     do not run until the control command "go"
 *   --lockstep   run only when told: "step MS [RX]" advances MS simulated ms
 *                (after RX bytes in all have come from the pty, when given)
 *   --pty-file   also write the pty path to PATH
 *
 * Fault injection (control commands): "adc N" holds the pot at N until the
 * next "adc"; "estop 0|1" and "estop_pulse MS" (pressed for MS simulated
 * ms); "glitch l|r N [US]" (N encoder steps at US us spacing, default 20);
 * "reset" (power-on reset); "hang" (only the watchdog recovers).
 *
 * First stdout line: "PTY /dev/pts/N". Then events and replies, one per line,
 * each starting with a letter and the simulated time in microseconds.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <pty.h>
#include <signal.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "avr_adc.h"
#include "avr_ioport.h"
#include "avr_uart.h"
#include "sim_avr.h"
#include "sim_elf.h"
#include "sim_irq.h"
#include "sim_io.h"
#include "sim_cycle_timers.h"

#define F_CPU_HZ 16000000ULL
#define CYC_PER_US (F_CPU_HZ / 1000000ULL)
#define VREF_MV 5000

static avr_t *avr;
static int pty_master = -1, pty_slave = -1;

/* ---- byte rings ---------------------------------------------------------- */
typedef struct {
    uint8_t *buf;
    size_t cap, head, len; /* head: read index */
    uint64_t dropped;
} ring_t;

static void ring_init(ring_t *r, size_t cap) {
    r->buf = malloc(cap);
    r->cap = cap;
    r->head = r->len = 0;
    r->dropped = 0;
}
static void ring_put(ring_t *r, uint8_t b) {
    if (r->len == r->cap) { /* drop the oldest */
        r->head = (r->head + 1) % r->cap;
        r->len--;
        r->dropped++;
    }
    r->buf[(r->head + r->len) % r->cap] = b;
    r->len++;
}
static uint8_t ring_peek(ring_t *r) { return r->buf[r->head]; }
static void ring_pop(ring_t *r, size_t n) {
    r->head = (r->head + n) % r->cap;
    r->len -= n;
}

static ring_t to_avr, from_avr;
static uint64_t rx_total, tx_total; /* bytes read from / written to the pty master */
static avr_irq_t *uart_in;
static int uart_xoff;
static int log_rx;

/* ---- pins ---------------------------------------------------------------- */
static avr_irq_t *irq_estop, *irq_enc[2][2], *irq_adc0;
static int estop_level = 1;
static uint32_t adc_mv;
static int adc_count = 0;
static int enc_phase[2] = {2, 2}; /* idle at A=B=1: simavr runs ~5x slower while an INT pin is low */
static int64_t enc_pos[2];       /* steps delivered (signed) */
static int64_t enc_pending[2];   /* steps still to deliver */
static uint32_t edge_cycles = 100 * CYC_PER_US;
static int enc_timer_armed;
static const uint8_t kPhaseAB[4] = {0, 2, 3, 1}; /* AB, A is bit 1 */

static int relay[2] = {0, 0}, relay_reported[2] = {0, 0};
typedef struct {
    int level;
    avr_cycle_count_t rise;
    avr_cycle_count_t last_rise;
    uint32_t width_us;    /* last measured pulse */
    uint32_t reported_us; /* last value printed */
} pwm_t;
static pwm_t servo[2];
static volatile int reset_seen;
static void (*orig_reset)(avr_t *);

static uint64_t now_us(void) { return avr->cycle / CYC_PER_US; }

static void out(const char *fmt, ...) __attribute__((format(printf, 1, 2)));
static void out(const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vfprintf(stdout, fmt, ap);
    va_end(ap);
    fputc('\n', stdout);
}

/* ---- UART ---------------------------------------------------------------- */
static void uart_out_cb(avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq; (void)param;
    ring_put(&from_avr, (uint8_t)value);
}
static void uart_xon_cb(avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq; (void)value; (void)param;
    uart_xoff = 0;
}
static void uart_xoff_cb(avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq; (void)value; (void)param;
    uart_xoff = 1;
}
static void uart_quiet(void) {
    uint32_t f = 0;
    avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &f);
    f &= ~AVR_UART_FLAG_STDIO;
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &f);
}

/* push host bytes into the simulated UART while its input FIFO has room */
static void pump_to_avr(void) {
    while (to_avr.len && !uart_xoff) {
        uint8_t b = ring_peek(&to_avr);
        ring_pop(&to_avr, 1);
        avr_raise_irq(uart_in, b);
        if (b == '\n' && log_rx) out("X %llu", (unsigned long long)now_us());
    }
}

/* ---- outputs ------------------------------------------------------------- */
static void relay_cb(avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq;
    int i = (int)(intptr_t)param;
    relay[i] = value ? 1 : 0;
}
/* Called after every instruction: one PORTH write changes both pins in the
 * same instruction, so report the pair once, as the hardware sees it. */
static inline void relay_report(void) {
    if (relay[0] != relay_reported[0] || relay[1] != relay_reported[1]) {
        relay_reported[0] = relay[0];
        relay_reported[1] = relay[1];
        out("R %llu %d %d", (unsigned long long)now_us(), relay[0], relay[1]);
    }
}
static void servo_cb(avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq;
    pwm_t *p = &servo[(int)(intptr_t)param];
    int v = value ? 1 : 0;
    if (v == p->level) return;
    p->level = v;
    if (v) {
        p->rise = p->last_rise = avr->cycle;
    } else if (p->rise) {
        avr_cycle_count_t w = avr->cycle - p->rise;
        /* simavr lands timer pin edges 5..9 cycles late at this prescaler:
         * floor to whole microseconds; ignore sub-100 us set-up glitches */
        if (w >= 100 * CYC_PER_US) p->width_us = (uint32_t)(w / CYC_PER_US);
    }
}
/* Report servo widths when they change; 0 when no pulse for 40 ms. */
static void servo_check(void) {
    for (int i = 0; i < 2; i++) {
        pwm_t *p = &servo[i];
        if (p->width_us &&
            (avr->cycle - p->last_rise) > 40000 * CYC_PER_US && p->level == 0) {
            p->width_us = 0;
            p->rise = 0;
        }
    }
    if (servo[0].width_us != servo[0].reported_us || servo[1].width_us != servo[1].reported_us) {
        servo[0].reported_us = servo[0].width_us;
        servo[1].reported_us = servo[1].width_us;
        out("S %llu %u %u", (unsigned long long)now_us(), servo[0].width_us, servo[1].width_us);
    }
}

/* ---- inputs -------------------------------------------------------------- */
/* Inputs are driven like real push-pull signals: when the firmware's own
 * PORT writes (internal pull-ups) pull a driven pin to another level, the
 * harness drives it back before the next instruction. (simavr's
 * IOPORT_SET_EXTERNAL does this too but slows the simulation ~13x.) */
static int force_inputs;
static int inputs_dirty;
typedef struct {
    avr_irq_t *irq;
    int level;
} input_t;
static input_t inputs[5]; /* e-stop, left A, left B, right A, right B */
static int n_inputs;
static void input_cb(avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq;
    input_t *in = (input_t *)param;
    if ((int)(value ? 1 : 0) != in->level) inputs_dirty = 1;
}
static input_t *input_for(avr_irq_t *irq) {
    for (int i = 0; i < n_inputs; i++)
        if (inputs[i].irq == irq) return &inputs[i];
    input_t *in = &inputs[n_inputs++];
    in->irq = irq;
    in->level = -1;
    avr_irq_register_notify(irq, input_cb, in);
    return in;
}
static void drive(avr_irq_t *irq, char port, int bit, int level) {
    (void)port; (void)bit;
    input_t *in = input_for(irq);
    in->level = level ? 1 : 0;
    /* after a chip reset the PIN registers are cleared but the IRQ still
     * holds the old level (and filters a same-value raise): bounce it */
    if (force_inputs) avr_raise_irq(irq, level ? 0 : 1);
    avr_raise_irq(irq, (uint32_t)in->level);
}
static inline void inputs_enforce(void) {
    if (!inputs_dirty) return;
    inputs_dirty = 0;
    for (int i = 0; i < n_inputs; i++)
        if ((int)inputs[i].irq->value != inputs[i].level) avr_raise_irq(inputs[i].irq, (uint32_t)inputs[i].level);
}
static const char kEncPort[2] = {'E', 'D'};
static const int kEncBit[2][2] = {{4, 5}, {3, 2}}; /* {A, B}: D2/D3 = PE4/PE5, D18/D19 = PD3/PD2 */
static void apply_enc_pins(int w) {
    uint8_t ab = kPhaseAB[enc_phase[w]];
    drive(irq_enc[w][0], kEncPort[w], kEncBit[w][0], (ab >> 1) & 1);
    drive(irq_enc[w][1], kEncPort[w], kEncBit[w][1], ab & 1);
}
static void apply_inputs(void) {
    drive(irq_estop, 'A', 0, estop_level);
    apply_enc_pins(0);
    apply_enc_pins(1);
    avr_raise_irq(irq_adc0, adc_mv);
}
static avr_cycle_count_t enc_timer(avr_t *a, avr_cycle_count_t when, void *param) {
    (void)a; (void)param;
    int more = 0;
    for (int w = 0; w < 2; w++) {
        if (enc_pending[w] > 0) {
            enc_phase[w] = (enc_phase[w] + 1) & 3;
            enc_pending[w]--;
            enc_pos[w]++;
            /* only one pin changes per step */
            apply_enc_pins(w);
        } else if (enc_pending[w] < 0) {
            enc_phase[w] = (enc_phase[w] + 3) & 3;
            enc_pending[w]++;
            enc_pos[w]--;
            apply_enc_pins(w);
        }
        if (enc_pending[w]) more = 1;
    }
    if (!more) {
        enc_timer_armed = 0;
        return 0;
    }
    return when + edge_cycles;
}
/* A glitch: N steps on one wheel at a fast spacing (an EMI burst), on its own
 * timer so it neither waits for nor delays the "enc" queue. */
static int64_t glitch_pending[2];
static uint32_t glitch_cycles[2];
static avr_cycle_count_t glitch_timer(avr_t *a, avr_cycle_count_t when, void *param) {
    (void)a;
    int w = (int)(intptr_t)param;
    if (!glitch_pending[w]) return 0;
    int up = glitch_pending[w] > 0;
    enc_phase[w] = (enc_phase[w] + (up ? 1 : 3)) & 3;
    glitch_pending[w] += up ? -1 : 1;
    enc_pos[w] += up ? 1 : -1;
    apply_enc_pins(w);
    return glitch_pending[w] ? when + glitch_cycles[w] : 0;
}
static void glitch(int w, int64_t n, uint32_t spacing_us) {
    int armed = glitch_pending[w] != 0;
    glitch_pending[w] += n;
    glitch_cycles[w] = spacing_us * CYC_PER_US;
    if (!armed && glitch_pending[w])
        avr_cycle_timer_register(avr, glitch_cycles[w], glitch_timer, (void *)(intptr_t)w);
}

/* "estop_pulse MS": pressed now, released MS simulated ms later */
static avr_cycle_count_t estop_release(avr_t *a, avr_cycle_count_t when, void *param) {
    (void)a; (void)when; (void)param;
    estop_level = 1;
    drive(irq_estop, 'A', 0, 1);
    return 0;
}

static void enc_arm(void) {
    if (!enc_timer_armed) {
        enc_timer_armed = 1;
        avr_cycle_timer_register(avr, edge_cycles, enc_timer, NULL);
    }
}
static void set_adc_count(int c) {
    if (c < 0) c = 0;
    if (c > 1023) c = 1023;
    adc_count = c;
    /* simavr: ADC = mV * 1023 / VREF (truncated); pick the smallest mV that
     * reads back as c */
    adc_mv = (uint32_t)((c * VREF_MV + 1022) / 1023);
    avr_raise_irq(irq_adc0, adc_mv);
}

/* A hung loop: interrupts off, PC on an "rjmp ." placed at the top of flash
 * (the bootloader area, unused here). Only the hardware watchdog gets out. */
static void hang(void) {
    uint32_t addr = (avr->flashend - 1) & ~1u;
    avr->flash[addr] = 0xFF; /* rjmp .-2 = 0xCFFF, little endian */
    avr->flash[addr + 1] = 0xCF;
    avr->sreg[S_I] = 0;
    avr->pc = addr;
}

/* Power-on reset in the middle of a run (a brown-out or a loose supply):
 * MCUSR reads PORF only, as after power-up. */
#define MCUSR_ADDR 0x54 /* I/O 0x34 on the ATmega2560 */
static void power_on_reset(void) {
    avr_reset(avr);
    avr->data[MCUSR_ADDR] = 0x01; /* PORF */
}

static void my_reset(avr_t *a) {
    if (orig_reset) orig_reset(a);
    reset_seen = 1;
}
/* libsimavr logs go to stderr, never to the control channel */
static void log_to_stderr(avr_t *a, const int level, const char *fmt, va_list ap) {
    (void)a;
    if (level <= LOG_WARNING) vfprintf(stderr, fmt, ap);
}
static void my_sleep(avr_t *a, avr_cycle_count_t how_long) { (void)a; (void)how_long; }

/* ---- control channel ----------------------------------------------------- */
static int running = 1, paused = 0, lockstep = 0;
static avr_cycle_count_t step_until = 0;
static int step_pending = 0;
static uint64_t step_rx_need = 0; /* "step MS RX": wait until RX host bytes have arrived */

static void status(void) {
    out("P %llu %d %d %u %u %d %lld %lld %d %lld %lld %llu",
        (unsigned long long)now_us(), relay[0], relay[1], servo[0].width_us, servo[1].width_us,
        adc_count, (long long)enc_pos[0], (long long)enc_pos[1], estop_level,
        (long long)enc_pending[0], (long long)enc_pending[1],
        (unsigned long long)from_avr.dropped);
}

static void command(char *line) {
    char verb[32] = {0}, a1[32] = {0}, a2[32] = {0};
    int n = sscanf(line, "%31s %31s %31s", verb, a1, a2);
    if (n <= 0) return;
    unsigned long long t = now_us();
    if (!strcmp(verb, "?") || !strcmp(verb, "status")) {
        status();
        return;
    } else if (!strcmp(verb, "adc") && n >= 2) {
        set_adc_count(atoi(a1));
    } else if (!strcmp(verb, "mv") && n >= 2) {
        adc_mv = (uint32_t)atoi(a1);
        adc_count = (int)(adc_mv * 1023 / VREF_MV);
        avr_raise_irq(irq_adc0, adc_mv);
    } else if (!strcmp(verb, "enc") && n >= 3 && (a1[0] == 'l' || a1[0] == 'r')) {
        int w = a1[0] == 'l' ? 0 : 1;
        enc_pending[w] += atoll(a2);
        if (enc_pending[w]) enc_arm();
    } else if (!strcmp(verb, "edge_us") && n >= 2 && atoi(a1) > 0) {
        edge_cycles = (uint32_t)atoi(a1) * CYC_PER_US;
    } else if (!strcmp(verb, "estop") && n >= 2) {
        estop_level = atoi(a1) ? 1 : 0;
        drive(irq_estop, 'A', 0, estop_level);
    } else if (!strcmp(verb, "estop_pulse") && n >= 2 && atoi(a1) > 0) {
        estop_level = 0;
        drive(irq_estop, 'A', 0, 0);
        avr_cycle_timer_cancel(avr, estop_release, NULL);
        avr_cycle_timer_register(avr, (avr_cycle_count_t)atoll(a1) * 1000 * CYC_PER_US, estop_release,
                                 NULL);
    } else if (!strcmp(verb, "glitch") && n >= 3 && (a1[0] == 'l' || a1[0] == 'r')) {
        char a3[32] = {0};
        int us = sscanf(line, "%*s %*s %*s %31s", a3) == 1 && atoi(a3) > 0 ? atoi(a3) : 20;
        glitch(a1[0] == 'l' ? 0 : 1, atoll(a2), (uint32_t)us);
    } else if (!strcmp(verb, "reset")) {
        power_on_reset();
    } else if (!strcmp(verb, "log") && n >= 3 && !strcmp(a1, "rx")) {
        log_rx = atoi(a2) != 0;
    } else if (!strcmp(verb, "hang")) {
        hang();
    } else if (!strcmp(verb, "go")) {
        paused = 0;
    } else if (!strcmp(verb, "pause")) {
        paused = 1;
    } else if (!strcmp(verb, "step") && n >= 2 && lockstep) {
        /* on the step grid: the last instruction of a step overshoots by a few
         * cycles, which must not add up over thousands of steps */
        step_until = (step_until && step_until <= avr->cycle ? step_until : avr->cycle) +
                     (avr_cycle_count_t)atoll(a1) * 1000 * CYC_PER_US;
        step_rx_need = n >= 3 ? strtoull(a2, NULL, 10) : 0;
        step_pending = 1;
        return; /* replied with "T" when done */
    } else if (!strcmp(verb, "quit")) {
        running = 0;
    } else {
        out("E %llu bad command: %s", t, line);
        return;
    }
    out("K %llu %s", t, verb);
}

static char ctl_buf[1024];
static size_t ctl_len;
static int stdin_open = 1;

static void service_stdin(void) {
    if (!stdin_open) return;
    char tmp[512];
    for (;;) {
        ssize_t r = read(0, tmp, sizeof tmp);
        if (r == 0) { /* control channel closed: stop */
            stdin_open = 0;
            running = 0;
            return;
        }
        if (r < 0) return;
        for (ssize_t i = 0; i < r; i++) {
            char c = tmp[i];
            if (c == '\n') {
                ctl_buf[ctl_len] = 0;
                if (ctl_len && ctl_buf[ctl_len - 1] == '\r') ctl_buf[ctl_len - 1] = 0;
                command(ctl_buf);
                ctl_len = 0;
            } else if (ctl_len < sizeof ctl_buf - 1) {
                ctl_buf[ctl_len++] = c;
            }
        }
    }
}

static void service_pty(void) {
    uint8_t tmp[1024];
    for (;;) {
        ssize_t r = read(pty_master, tmp, sizeof tmp);
        if (r <= 0) break;
        for (ssize_t i = 0; i < r; i++) ring_put(&to_avr, tmp[i]);
        rx_total += (uint64_t)r;
    }
    while (from_avr.len) {
        size_t chunk = from_avr.cap - from_avr.head;
        if (chunk > from_avr.len) chunk = from_avr.len;
        ssize_t w = write(pty_master, from_avr.buf + from_avr.head, chunk);
        if (w <= 0) break;
        ring_pop(&from_avr, (size_t)w);
        tx_total += (uint64_t)w;
    }
}

static void service_io(void) {
    service_stdin();
    service_pty();
    pump_to_avr();
    servo_check();
    fflush(stdout);
}

static uint64_t wall_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (uint64_t)ts.tv_sec * 1000000000ULL + (uint64_t)ts.tv_nsec;
}

static void usage(void) {
    fprintf(stderr,
            "usage: tr_harness [--speed S] [--paused] [--lockstep] [--pty-file PATH] fw.elf\n");
    exit(2);
}

int main(int argc, char **argv) {
    double speed = 1.0;
    const char *elf = NULL, *pty_file = NULL;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--speed") && i + 1 < argc)
            speed = atof(argv[++i]);
        else if (!strcmp(argv[i], "--paused"))
            paused = 1;
        else if (!strcmp(argv[i], "--lockstep"))
            lockstep = 1;
        else if (!strcmp(argv[i], "--pty-file") && i + 1 < argc)
            pty_file = argv[++i];
        else if (argv[i][0] == '-')
            usage();
        else
            elf = argv[i];
    }
    if (!elf) usage();
    signal(SIGPIPE, SIG_IGN);

    avr_global_logger_set(log_to_stderr);
    elf_firmware_t fw;
    memset(&fw, 0, sizeof fw);
    if (elf_read_firmware(elf, &fw) != 0) {
        fprintf(stderr, "tr_harness: cannot read %s\n", elf);
        return 1;
    }
    avr = avr_make_mcu_by_name("atmega2560");
    if (!avr) {
        fprintf(stderr, "tr_harness: no atmega2560 core in libsimavr\n");
        return 1;
    }
    avr_init(avr);
    avr->log = 0;
    fw.frequency = (uint32_t)F_CPU_HZ;
    avr_load_firmware(avr, &fw);
    avr->frequency = (uint32_t)F_CPU_HZ;
    avr->vcc = avr->avcc = avr->aref = VREF_MV;
    avr->sleep = my_sleep;
    orig_reset = avr->reset;
    avr->reset = my_reset;

    /* pty */
    struct termios tio;
    char name[256];
    if (openpty(&pty_master, &pty_slave, name, NULL, NULL) < 0) {
        perror("openpty");
        return 1;
    }
    tcgetattr(pty_slave, &tio);
    cfmakeraw(&tio);
    tcsetattr(pty_slave, TCSANOW, &tio);
    fcntl(pty_master, F_SETFL, fcntl(pty_master, F_GETFL) | O_NONBLOCK);
    fcntl(0, F_SETFL, fcntl(0, F_GETFL) | O_NONBLOCK);
    setvbuf(stdout, NULL, _IOFBF, 1 << 16);
    ring_init(&to_avr, 1 << 16);
    ring_init(&from_avr, 1 << 20);

    uart_quiet();
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT),
                            uart_out_cb, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON),
                            uart_xon_cb, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF),
                            uart_xoff_cb, NULL);
    uart_in = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);

    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('H'), 4), relay_cb,
                            (void *)0);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('H'), 5), relay_cb,
                            (void *)1);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('B'), 5), servo_cb,
                            (void *)0);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('B'), 6), servo_cb,
                            (void *)1);
    irq_estop = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('A'), 0);
    irq_enc[0][0] = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('E'), 4); /* D2  left A */
    irq_enc[0][1] = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('E'), 5); /* D3  left B */
    irq_enc[1][0] = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('D'), 3); /* D18 right A */
    irq_enc[1][1] = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('D'), 2); /* D19 right B */
    irq_adc0 = avr_io_getirq(avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC0);
    set_adc_count(493);
    apply_inputs();

    out("PTY %s", name);
    fflush(stdout);
    if (pty_file) {
        FILE *f = fopen(pty_file, "w");
        if (f) {
            fprintf(f, "%s\n", name);
            fclose(f);
        }
    }

    const avr_cycle_count_t chunk = 1000 * CYC_PER_US; /* service I/O every 1 ms sim */
    uint64_t wall0 = wall_ns();
    avr_cycle_count_t cyc0 = avr->cycle;
    int was_stopped = 1;
    while (running) {
        int can_run = !paused && (!lockstep || (step_pending && rx_total >= step_rx_need));
        if (!can_run) {
            struct pollfd pfd[2] = {{0, POLLIN, 0}, {pty_master, POLLIN, 0}};
            poll(pfd, stdin_open ? 2 : 1, 5);
            service_io();
            was_stopped = 1;
            continue;
        }
        if (was_stopped) { /* restart the wall clock reference */
            wall0 = wall_ns();
            cyc0 = avr->cycle;
            was_stopped = 0;
        }
        avr_cycle_count_t target = avr->cycle + chunk;
        if (lockstep && step_until < target) target = step_until;
        while (avr->cycle < target) {
            int st = avr_run(avr);
            relay_report();
            inputs_enforce();
            if (reset_seen) {
                reset_seen = 0;
                uart_quiet();
                force_inputs = 1;
                apply_inputs();
                force_inputs = 0;
                servo[0].level = servo[1].level = 0;
                out("B %llu reset", (unsigned long long)now_us());
            }
            if (st == cpu_Done || st == cpu_Crashed) {
                out("D %llu cpu stopped state=%d", (unsigned long long)now_us(), st);
                fflush(stdout);
                running = 0;
                break;
            }
        }
        service_io();
        if (lockstep && step_pending && avr->cycle >= step_until) {
            step_pending = 0;
            out("T %llu %llu %llu", (unsigned long long)now_us(), (unsigned long long)tx_total,
                (unsigned long long)rx_total);
            fflush(stdout);
        }
        if (speed > 0) {
            uint64_t sim_ns = (uint64_t)((double)(avr->cycle - cyc0) * 1e9 / F_CPU_HZ / speed);
            uint64_t el = wall_ns() - wall0;
            if (sim_ns > el + 500000ULL) {
                uint64_t d = sim_ns - el;
                struct timespec ts = {(time_t)(d / 1000000000ULL), (long)(d % 1000000000ULL)};
                nanosleep(&ts, NULL);
            }
        }
    }
    service_pty();
    fflush(stdout);
    return 0;
}
