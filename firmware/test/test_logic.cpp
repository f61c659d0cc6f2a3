// Host unit tests of the firmware's portable logic (codec, line reader,
// quadrature decoder, pot conversion, articulation loop, command timeout,
// e-stop, safe state). Built with -fsanitize=address,undefined.
#include <stdio.h>
#include <string.h>

#include <string>

#include "controller.h"
#include "quadrature.h"

using namespace tr;

static int g_fail = 0, g_checks = 0;
#define CHECK(c)                                                        \
    do {                                                                \
        ++g_checks;                                                     \
        if (!(c)) {                                                     \
            ++g_fail;                                                   \
            fprintf(stderr, "%s:%d: CHECK failed: %s\n", __FILE__, __LINE__, #c); \
        }                                                               \
    } while (0)
#define CHECK_EQ(a, b)                                                              \
    do {                                                                            \
        ++g_checks;                                                                 \
        long long _a = (long long)(a), _b = (long long)(b);                         \
        if (_a != _b) {                                                             \
            ++g_fail;                                                               \
            fprintf(stderr, "%s:%d: %s == %lld, expected %lld\n", __FILE__, __LINE__, #a, _a, _b); \
        }                                                                           \
    } while (0)

static bool parse(const char* s, int8_t d, int32_t* v, bool uns = false) {
    return parse_scaled(s, strlen(s), d, uns, v);
}
static std::string fmt(int32_t v, int8_t d, bool uns = false) {
    char b[16];
    return std::string(b, format_scaled(v, d, uns, b));
}

static void test_numbers() {
    int32_t v;
    CHECK(parse("0", -1, &v) && v == 0);
    CHECK(parse("-2147483648", -1, &v) && v == INT32_MIN);
    CHECK(parse("2147483647", -1, &v) && v == INT32_MAX);
    CHECK(!parse("2147483648", -1, &v));
    CHECK(!parse("-2147483649", -1, &v));
    CHECK(parse("4294967295", -1, &v, true) && (uint32_t)v == 4294967295u);
    CHECK(!parse("4294967296", -1, &v, true));
    CHECK(!parse("-1", -1, &v, true));
    CHECK(parse("+5", -1, &v) && v == 5);
    CHECK(parse("007", -1, &v) && v == 7);
    CHECK(!parse("", -1, &v));
    CHECK(!parse("-", -1, &v));
    CHECK(!parse("1.0", -1, &v));
    CHECK(!parse("1e3", 2, &v));
    CHECK(!parse(".", 2, &v));
    CHECK(!parse("1.2.3", 2, &v));
    CHECK(!parse(" 1", 2, &v));
    CHECK(!parse("nan", 2, &v));
    CHECK(parse("12.34", 2, &v) && v == 1234);
    CHECK(parse("12.3", 2, &v) && v == 1230);
    CHECK(parse("12", 2, &v) && v == 1200);
    CHECK(parse(".5", 2, &v) && v == 50);
    CHECK(parse("5.", 2, &v) && v == 500);
    CHECK(parse("-0.00", 2, &v) && v == 0);
    CHECK(parse("0.125", 2, &v) && v == 13);    // half away from zero
    CHECK(parse("-0.125", 2, &v) && v == -13);  // half away from zero
    CHECK(parse("0.12499", 2, &v) && v == 12);
    CHECK(parse("-0.004", 2, &v) && v == 0);
    CHECK(parse("0.1932075", 7, &v) && v == 1932075);
    CHECK(parse("214.7483647", 7, &v) && v == INT32_MAX);
    CHECK(!parse("214.7483648", 7, &v));
    CHECK(!parse("99999999999", 2, &v));
    CHECK(fmt(0, 2) == "0.00");
    CHECK(fmt(5, 2) == "0.05");
    CHECK(fmt(-5, 2) == "-0.05");
    CHECK(fmt(1234, 2) == "12.34");
    CHECK(fmt(-1234, 1) == "-123.4");
    CHECK(fmt(1902250, 7) == "0.1902250");
    CHECK(fmt(INT32_MIN, -1) == "-2147483648");
    CHECK(fmt(INT32_MIN, 2) == "-21474836.48");
    CHECK(fmt(-1, -1, true) == "4294967295");
    CHECK(fmt(10, 1) == "1.0");
    CHECK_EQ(div_round_half_away(5, 2), 3);
    CHECK_EQ(div_round_half_away(-5, 2), -3);
    CHECK_EQ(div_round_half_away(4, 3), 1);
    CHECK_EQ(div_round_half_away(-4, 3), -1);
}

static void test_codec() {
    char out[kEncodeBufferBytes];
    int32_t ak[2] = {7, 1};
    size_t n = encode(PTRAK, ak, out, sizeof out);
    CHECK(std::string(out, n) == "$PTRAK,7,1*5A\r\n");
    Decoded d;
    CHECK(decode(out, n, &d) == DEC_OK && d.id == PTRAK && d.n == 2 && d.v[0] == 7 && d.v[1] == 1);
    const char* cm = "  $PTRCM,7,12.50,55.0,20.0,1*58 \r\n";
    CHECK(decode(cm, strlen(cm), &d) == DEC_OK && d.id == PTRCM && d.v[1] == 1250 && d.v[2] == 550);
    const char* lower = "$PTRAK,7,1*5a";
    CHECK(decode(lower, strlen(lower), &d) == DEC_OK);
    CHECK(decode("$PTRAK,7,1*5B", 13, &d) == DEC_CHECKSUM);
    CHECK(decode("", 0, &d) == DEC_FRAMING);
    CHECK(decode("$*00", 4, &d) == DEC_UNKNOWN);
    // every message round-trips at its longest
    for (int k = 0; k < MSG_COUNT; ++k) {
        int32_t v[kMaxFields];
        for (int i = 0; i < kMessages[k].n_fields; ++i) v[i] = kMessages[k].fields[i].is_unsigned ? -1 : INT32_MIN;
        n = encode((int8_t)k, v, out, sizeof out);
        CHECK(n > 0 && n <= kEncodeBufferBytes);
        DecodeError e = decode(out, n, &d);
        CHECK(e == DEC_OK || e == DEC_TOO_LONG);  // INT32_MIN everywhere overflows 160 on purpose
    }
    // a telemetry sentence at realistic extremes fits in 160
    Controller c;
    c.boot(0, 0);
    n = c.telemetry(4294967295u, INT32_MIN, INT32_MIN, out, sizeof out);
    CHECK(n - 2 <= kMaxSentenceBytes);
    CHECK(decode(out, n, &d) == DEC_OK && d.id == PTRTL);
}

static bool feed_line(LineReader& r, const std::string& s) {
    bool done = false;
    for (char c : s) done = r.feed((uint8_t)c);
    return done;
}

static void test_line_reader() {
    LineReader r;
    CHECK(feed_line(r, "  $PTRAK,7,1*5A\r\n"));
    CHECK(std::string(r.line(), r.len()) == "$PTRAK,7,1*5A" && !r.overflowed());
    std::string s160(160, 'x'), s161(161, 'x');
    CHECK(feed_line(r, s160 + "\r\n") && r.len() == 160 && !r.overflowed());
    CHECK(feed_line(r, s161 + "\r\n") && r.overflowed());
    CHECK(feed_line(r, s160 + "    \r\n") && r.len() == 160 && !r.overflowed());
    CHECK(feed_line(r, s160 + "  x\r\n") && r.overflowed());
    CHECK(feed_line(r, "\n") && r.len() == 0 && !r.overflowed());
    CHECK(feed_line(r, std::string(5000, 'g') + "\n") && r.overflowed());
    CHECK(feed_line(r, "$PTRAK,7,1*5A\n") && !r.overflowed() && r.len() == 13);
}

static void quad_steps(Quadrature& q, int steps, uint8_t& phase) {
    static const uint8_t ab[4] = {0, 2, 3, 1};  // forward: A leads B
    for (int i = 0; i < (steps < 0 ? -steps : steps); ++i) {
        phase = (uint8_t)((phase + (steps > 0 ? 1 : 3)) & 3);
        q.update(ab[phase]);
    }
}

static void test_quadrature() {
    Quadrature q;
    q.reset(0);
    uint8_t ph = 0;
    quad_steps(q, 4, ph);
    CHECK_EQ(q.count, 4);
    quad_steps(q, 1001, ph);
    CHECK_EQ(q.count, 1005);
    quad_steps(q, -2010, ph);
    CHECK_EQ(q.count, -1005);
    CHECK_EQ(q.errors, 0);
    q.update(q.state);  // no change (an ISR on a glitch)
    CHECK_EQ(q.count, -1005);
    q.update((uint8_t)(q.state ^ 3));  // both bits at once: missed edge
    CHECK_EQ(q.count, -1005);
    CHECK_EQ(q.errors, 1);
    Quadrature w;
    w.reset(0);
    w.count = INT32_MAX - 1;  // signed 32-bit counts
    uint8_t p2 = 0;
    quad_steps(w, 1, p2);
    CHECK_EQ(w.count, INT32_MAX);
}

static void test_articulation() {
    // paper calibration: centre 493, left 0.190225, right 0.1932075 deg/count
    CHECK_EQ(articulation_x100_from_sum(493 * 20, 4930, 1902250, 1932075), 0);
    CHECK_EQ(articulation_x100_from_sum(473 * 20, 4930, 1902250, 1932075), 380);    // left, +3.80
    CHECK_EQ(articulation_x100_from_sum(513 * 20, 4930, 1902250, 1932075), -386);   // right, -3.86
    CHECK_EQ(articulation_x100_from_sum(257 * 20, 4930, 1902250, 1932075), 4489);   // +44.89
    CHECK_EQ(articulation_x100_from_sum(0, 4930, 1902250, 1932075), 9378);
    CHECK_EQ(articulation_x100_from_sum(1023 * 20, 4930, 1902250, 1932075), -10240);
    CHECK_EQ(pot_x10_from_sum(9861), 4931);  // 493.05 -> 493.1 (half away)
    CHECK_EQ(pot_x10_from_sum(9860), 4930);
    CHECK_EQ(relay_wanted(0, -201, 200), RELAY_LEFT);   // target further left
    CHECK_EQ(relay_wanted(0, -200, 200), RELAY_OFF);
    CHECK_EQ(relay_wanted(0, 200, 200), RELAY_OFF);
    CHECK_EQ(relay_wanted(0, 201, 200), RELAY_RIGHT);
    CHECK_EQ(relay_wanted(1000, 0, 200), RELAY_LEFT);
    CHECK_EQ(relay_wanted(-1000, 0, 200), RELAY_RIGHT);
    RelayDriver r;
    r.reset();
    CHECK_EQ(r.step(RELAY_LEFT, 5, 100), RELAY_LEFT);  // first change is free
    CHECK_EQ(r.step(RELAY_OFF, 50, 100), RELAY_LEFT);  // too soon
    CHECK_EQ(r.step(RELAY_RIGHT, 104, 100), RELAY_LEFT);
    CHECK_EQ(r.step(RELAY_RIGHT, 105, 100), RELAY_RIGHT);
    CHECK(!(r.left() && r.right()));
    r.force_off(106);  // safety: immediate
    CHECK_EQ(r.state, RELAY_OFF);
    CHECK_EQ(r.step(RELAY_LEFT, 150, 100), RELAY_OFF);
    CHECK_EQ(r.step(RELAY_LEFT, 206, 100), RELAY_LEFT);
    CHECK_EQ(pulse_us_from_pct_x10(500, 100, 900), 1500);
    CHECK_EQ(pulse_us_from_pct_x10(950, 100, 900), 1900);
    CHECK_EQ(pulse_us_from_pct_x10(-50, 100, 900), 1100);
    CHECK_EQ(pulse_us_from_pct_x10(1234, 0, 1000), 2000);
    CHECK_EQ(timer1_ticks_from_us(1500), 3000);
    CHECK_EQ(reset_cause_from_mcusr(0x01), RESET_POWER_ON);
    CHECK_EQ(reset_cause_from_mcusr(0x02), RESET_EXTERNAL);
    CHECK_EQ(reset_cause_from_mcusr(0x04), RESET_BROWN_OUT);
    CHECK_EQ(reset_cause_from_mcusr(0x09), RESET_WATCHDOG);
    CHECK_EQ(reset_cause_from_mcusr(0x00), RESET_POWER_ON);
}

// ---- controller ---------------------------------------------------------
struct Rig {
    Controller c;
    char out[kEncodeBufferBytes];
    std::string last;
    void boot(uint8_t cause = 0) { c.boot(cause, 0); }
    int send(const std::string& body, uint32_t now) {  // returns ack accepted or -1
        std::string s = "$" + body + "*";
        uint8_t cs = checksum(body.data(), body.size());
        s += hex_digit(cs >> 4);
        s += hex_digit(cs & 15);
        return raw(s, now);
    }
    int raw(const std::string& s, uint32_t now) {
        size_t n = c.handle_line(s.data(), s.size(), false, now, out, sizeof out);
        last.assign(out, n);
        if (!n) return -1;
        Decoded d;
        if (decode(out, n, &d) != DEC_OK || d.id != PTRAK) return -2;
        return d.v[1];
    }
};

static const char* kGoodCfg = "PTRCF,1,493.0,0.1902250,0.1932075,2.00,100,500,45.0,10.0,50.0,90.0,0.0,80.0";

static void test_controller() {
    Rig r;
    r.boot();
    CHECK_EQ(r.c.state(), STATE_UNCONFIGURED);
    CHECK_EQ(r.c.faults(), FAULT_CONFIG);
    CHECK_EQ(r.c.swash_us(), 1500);
    CHECK_EQ(r.c.throttle_us(), 1000);
    char bt[kEncodeBufferBytes];
    size_t n = r.c.boot_sentence(bt, sizeof bt);
    CHECK(std::string(bt, n) == "$PTRBT,1,0,0,1,0*5C\r\n");
    // command before config: refused
    CHECK_EQ(r.send("PTRCM,1,10.00,60.0,20.0,1", 10), 0);
    CHECK_EQ(r.c.state(), STATE_UNCONFIGURED);
    // out-of-range config: refused, stays unconfigured
    CHECK_EQ(r.send("PTRCF,2,493.0,0.1902250,0.1932075,2.00,100,500,45.0,60.0,50.0,90.0,0.0,80.0", 20), 0);
    CHECK_EQ(r.c.state(), STATE_UNCONFIGURED);
    CHECK(r.c.faults() & FAULT_CONFIG);
    CHECK_EQ(r.send("PTRCF,3,493.0,0.0,0.1932075,2.00,100,500,45.0,10.0,50.0,90.0,0.0,80.0", 20), 0);
    CHECK_EQ(r.send(kGoodCfg, 30), 1);
    CHECK_EQ(r.c.state(), STATE_SAFE);
    CHECK_EQ(r.c.faults(), 0);
    CHECK_EQ(r.c.last_seq(), 1);
    CHECK_EQ(r.c.swash_us(), 1500);
    // enable
    CHECK_EQ(r.send("PTRCM,5,10.00,60.0,20.0,1", 100), 1);
    CHECK_EQ(r.c.state(), STATE_ACTIVE);
    CHECK_EQ(r.c.swash_us(), 1600);
    CHECK_EQ(r.c.throttle_us(), 1200);
    CHECK_EQ(r.c.last_seq(), 5);
    // clamps: swash [10, 90] %, throttle [0, 80] %, target +-45
    CHECK_EQ(r.send("PTRCM,6,90.00,95.0,99.0,1", 110), 1);
    CHECK_EQ(r.c.swash_us(), 1900);
    CHECK_EQ(r.c.throttle_us(), 1800);
    CHECK_EQ(r.c.target_x100(), 4500);
    CHECK_EQ(r.send("PTRCM,7,-90.00,0.0,0.0,1", 120), 1);
    CHECK_EQ(r.c.swash_us(), 1100);
    CHECK_EQ(r.c.target_x100(), -4500);
    // articulation loop: target 10 deg left, measured 0 -> LEFT
    CHECK_EQ(r.send("PTRCM,8,10.00,50.0,0.0,1", 130), 1);
    r.c.pot_update(493 * 20, 130);
    CHECK(r.c.relay_left() && !r.c.relay_right());
    // measured 9 deg left (inside 2 deg), after the min interval -> OFF
    int32_t adc9 = 493 - 47;  // 47 * 0.190225 = 8.94 deg
    r.c.pot_update(adc9 * 20, 200);
    CHECK(r.c.relay_left());  // 70 ms < 100 ms min interval
    r.c.pot_update(adc9 * 20, 230);
    CHECK(!r.c.relay_left() && !r.c.relay_right());
    // target right of measured by more than threshold -> RIGHT
    CHECK_EQ(r.send("PTRCM,9,-5.00,50.0,0.0,1", 340), 1);
    r.c.pot_update(adc9 * 20, 340);
    CHECK(!r.c.relay_left() && r.c.relay_right());
    // bad sentences change nothing and are counted
    uint8_t st = r.c.state();
    uint16_t sw = r.c.swash_us();
    CHECK_EQ(r.raw("$PTRCM,10,40.00,90.0,80.0,0*00", 350), -1);
    CHECK_EQ(r.raw("garbage", 350), -1);
    CHECK_EQ(r.send("PTRTL,1,2,3,4.0,5.00,0,0,1500,1000,2,0,0,0", 350), -1);  // not for us
    CHECK_EQ(r.c.handle_line("x", 1, true, 350, r.out, sizeof r.out), 0u);    // overflowed
    CHECK_EQ(r.c.bad_sentences(), 4u);
    CHECK_EQ(r.c.state(), st);
    CHECK_EQ(r.c.swash_us(), sw);
    CHECK_EQ(r.c.last_seq(), 9);
    CHECK(r.c.relay_right());
    // command timeout: last command at 340, timeout 500 ms
    r.c.poll(false, 840);
    CHECK_EQ(r.c.state(), STATE_ACTIVE);
    r.c.poll(false, 841);
    CHECK_EQ(r.c.state(), STATE_SAFE);
    CHECK(r.c.faults() & FAULT_TIMEOUT);
    CHECK(!r.c.relay_left() && !r.c.relay_right());  // immediate, despite min interval
    CHECK_EQ(r.c.swash_us(), 1500);
    CHECK_EQ(r.c.throttle_us(), 1000);
    r.c.pot_update(493 * 20, 850);  // SAFE: loop does not drive relays
    CHECK(!r.c.relay_left() && !r.c.relay_right());
    // enable=0 keeps the fault; enable=1 clears it and re-enters ACTIVE
    CHECK_EQ(r.send("PTRCM,11,5.00,50.0,0.0,0", 900), 1);
    CHECK(r.c.faults() & FAULT_TIMEOUT);
    CHECK_EQ(r.c.state(), STATE_SAFE);
    CHECK_EQ(r.send("PTRCM,12,5.00,55.0,0.0,1", 910), 1);
    CHECK(!(r.c.faults() & FAULT_TIMEOUT));
    CHECK_EQ(r.c.state(), STATE_ACTIVE);
    r.c.pot_update(493 * 20, 1000);
    CHECK(r.c.relay_left());
    // e-stop: SAFE at once, enable refused while low, bit clears when high
    r.c.poll(true, 1005);
    CHECK_EQ(r.c.state(), STATE_SAFE);
    CHECK(r.c.faults() & FAULT_ESTOP);
    CHECK(!r.c.relay_left() && !r.c.relay_right());
    CHECK_EQ(r.c.swash_us(), 1500);
    CHECK_EQ(r.send("PTRCM,13,5.00,55.0,0.0,1", 1010), 0);
    CHECK_EQ(r.c.state(), STATE_SAFE);
    CHECK_EQ(r.send("PTRCM,14,5.00,55.0,0.0,0", 1010), 1);
    r.c.poll(false, 1020);
    CHECK(!(r.c.faults() & FAULT_ESTOP));
    CHECK_EQ(r.c.state(), STATE_SAFE);  // needs a fresh enable
    CHECK_EQ(r.send("PTRCM,15,5.00,55.0,0.0,1", 1030), 1);
    CHECK_EQ(r.c.state(), STATE_ACTIVE);
    // enable values other than 0/1 are refused and change nothing
    CHECK_EQ(r.send("PTRCM,16,5.00,95.0,0.0,2", 1040), 0);
    CHECK_EQ(r.c.swash_us(), 1550);
    // re-configuring drops to SAFE
    CHECK_EQ(r.send(kGoodCfg, 1050), 1);
    CHECK_EQ(r.c.state(), STATE_SAFE);
    // a bad config after a good one: unconfigured, FAULT_CONFIG, safe outputs
    CHECK_EQ(r.send("PTRCM,17,5.00,55.0,0.0,1", 1060), 1);
    CHECK_EQ(r.send("PTRCF,18,493.0,0.19,0.19,2.00,100,5,45.0,10.0,50.0,90.0,0.0,80.0", 1070), 0);
    CHECK_EQ(r.c.state(), STATE_UNCONFIGURED);
    CHECK(r.c.faults() & FAULT_CONFIG);
    CHECK_EQ(r.c.swash_us(), 1500);
    // telemetry decodes through the table
    n = r.c.telemetry(1234, -5, 7, r.out, sizeof r.out);
    Decoded d;
    CHECK(decode(r.out, n, &d) == DEC_OK && d.id == PTRTL);
    CHECK_EQ(d.v[0], 1234);
    CHECK_EQ(d.v[1], -5);
    CHECK_EQ(d.v[2], 7);
    CHECK_EQ(d.v[9], STATE_UNCONFIGURED);
    CHECK_EQ(d.v[11], 4);
    // watchdog reset: reported and flagged
    Rig w;
    w.boot(RESET_WATCHDOG);
    CHECK(w.c.faults() & FAULT_WATCHDOG);
    n = w.c.boot_sentence(bt, sizeof bt);
    CHECK(std::string(bt, n) == "$PTRBT,1,0,0,1,1*5D\r\n");
    CHECK_EQ(w.send(kGoodCfg, 10), 1);
    CHECK(w.c.faults() & FAULT_WATCHDOG);  // sticky until the next reset
    // timeout with millis() wrap-around
    Rig x;
    x.boot();
    CHECK_EQ(x.send(kGoodCfg, 0xFFFFFF00u), 1);
    CHECK_EQ(x.send("PTRCM,2,0.00,50.0,0.0,1", 0xFFFFFF00u), 1);
    x.c.poll(false, 0xFFFFFF00u + 500);
    CHECK_EQ(x.c.state(), STATE_ACTIVE);
    x.c.poll(false, 0xFFFFFF00u + 501);
    CHECK_EQ(x.c.state(), STATE_SAFE);
}

int main() {
    test_numbers();
    test_codec();
    test_line_reader();
    test_quadrature();
    test_articulation();
    test_controller();
    printf("host tests: %d checks, %d failed\n", g_checks, g_fail);
    return g_fail ? 1 : 0;
}
