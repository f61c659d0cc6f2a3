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
    CHECK(parse("-0", -1, &v) && v == 0);
    CHECK(parse("-2147483648", -1, &v) && v == INT32_MIN);
    CHECK(parse("2147483647", -1, &v) && v == INT32_MAX);
    CHECK(!parse("2147483648", -1, &v));
    CHECK(!parse("-2147483649", -1, &v));
    CHECK(!parse("99999999999", -1, &v));
    CHECK(!parse("00000000001", -1, &v));
    CHECK(parse("4294967295", -1, &v, true) && (uint32_t)v == 4294967295u);
    CHECK(!parse("4294967296", -1, &v, true));
    CHECK(!parse("-1", -1, &v, true));
    CHECK(!parse("-0", -1, &v, true));  // unsigned fields carry no sign at all
    // the one grammar: no '+', no leading zeros, no "5." or ".5"
    CHECK(!parse("+5", -1, &v));
    CHECK(!parse("007", -1, &v));
    CHECK(!parse("00", -1, &v));
    CHECK(!parse("+5", 2, &v));
    CHECK(!parse("5.", 2, &v));
    CHECK(!parse(".5", 2, &v));
    CHECK(!parse("05.5", 2, &v));
    CHECK(!parse("-.5", 2, &v));
    CHECK(!parse("", -1, &v));
    CHECK(!parse("-", -1, &v));
    CHECK(!parse("1.0", -1, &v));
    CHECK(!parse("1e3", 2, &v));
    CHECK(!parse(".", 2, &v));
    CHECK(!parse("1.2.3", 2, &v));
    CHECK(!parse(" 1", 2, &v));
    CHECK(!parse("1 ", 2, &v));
    CHECK(!parse("nan", 2, &v));
    CHECK(parse("12.34", 2, &v) && v == 1234);
    CHECK(parse("12.3", 2, &v) && v == 1230);
    CHECK(parse("12", 2, &v) && v == 1200);
    CHECK(parse("0.5", 2, &v) && v == 50);
    CHECK(parse("-0.00", 2, &v) && v == 0);
    CHECK(parse("-0.05", 2, &v) && v == -5);
    CHECK(!parse("0.125", 2, &v));  // more decimals than the field has: refused, not rounded
    CHECK(!parse("12.340", 2, &v));
    CHECK(parse("0.1932075", 7, &v) && v == 1932075);
    CHECK(parse("214.7483647", 7, &v) && v == INT32_MAX);
    CHECK(!parse("214.7483648", 7, &v));
    CHECK(parse("-21474836.48", 2, &v) && v == INT32_MIN);
    CHECK(!parse("21474836.48", 2, &v));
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
    // CRC-16/CCITT-FALSE check value (the catalogue's "check" for this CRC)
    CHECK_EQ(crc16("123456789", 9), 0x29B1);
    CHECK_EQ(crc16("", 0), 0xFFFF);
    char out[kEncodeBufferBytes];
    int32_t ak[3] = {7, 1, 0};
    size_t n = encode(PTRAK, ak, out, sizeof out);
    CHECK(std::string(out, n) == "$PTRAK,7,1,0*C93E\r\n");
    Decoded d;
    CHECK(decode(out, n, &d) == DEC_OK && d.id == PTRAK && d.n == 3 && d.v[0] == 7 && d.v[1] == 1);
    std::string cm = "  $PTRCM,7,12.50,55.0,20.0,1*";
    char crc[5];
    uint16_t c = crc16(cm.data() + 3, cm.size() - 4);
    for (int i = 0; i < 4; ++i) crc[i] = hex_digit((uint8_t)((c >> (12 - 4 * i)) & 15));
    cm += std::string(crc, 4) + " \r\n";
    CHECK(decode(cm.data(), cm.size(), &d) == DEC_OK && d.id == PTRCM && d.v[1] == 1250 && d.v[2] == 550);
    const char* lower = "$PTRAK,7,1,0*c93e";  // one spelling of the CRC: upper case
    CHECK(decode(lower, strlen(lower), &d) == DEC_CHECKSUM_FIELD);
    CHECK(decode("$PTRAK,7,1,0*C93F", 17, &d) == DEC_CHECKSUM);
    CHECK(decode("$PTRAK,7,1,0*3E", 15, &d) == DEC_FRAMING);  // a protocol-1 length checksum
    CHECK(decode("", 0, &d) == DEC_FRAMING);
    CHECK(decode("$*FFFF", 6, &d) == DEC_UNKNOWN);  // empty body: CRC of nothing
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
    Controller ctl;
    ctl.boot(0, 0);
    n = ctl.telemetry(4294967295u, INT32_MIN, INT32_MIN, out, sizeof out);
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
    CHECK_EQ(r.step(RELAY_OFF, 50, 100), RELAY_OFF);   // closing the valves never waits
    CHECK_EQ(r.step(RELAY_RIGHT, 149, 100), RELAY_OFF);  // opening one waits out the interval from 50
    CHECK_EQ(r.step(RELAY_RIGHT, 150, 100), RELAY_RIGHT);
    CHECK(!(r.left() && r.right()));
    CHECK_EQ(r.step(RELAY_LEFT, 200, 100), RELAY_RIGHT);  // a reversal waits too
    r.force_off(201);  // safety: immediate
    CHECK_EQ(r.state, RELAY_OFF);
    CHECK_EQ(r.step(RELAY_LEFT, 300, 100), RELAY_OFF);
    CHECK_EQ(r.step(RELAY_LEFT, 301, 100), RELAY_LEFT);
    // every change counted, the refused ones not: LEFT@5, OFF@50, RIGHT@150, the forced OFF@201, LEFT@301
    CHECK_EQ(r.switches, 5u);
    CHECK_EQ(r.step(RELAY_LEFT, 400, 100), RELAY_LEFT);  // no change, no count
    r.force_off(401);
    r.force_off(402);  // already off: not a switch
    CHECK_EQ(r.switches, 6u);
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
static std::string framed(const std::string& body) {
    std::string s = "$" + body + "*";
    uint16_t c = crc16(body.data(), body.size());
    for (int i = 0; i < 4; ++i) s += hex_digit((uint8_t)((c >> (12 - 4 * i)) & 15));
    return s;
}

struct Rig {
    Controller c;
    char out[kEncodeBufferBytes];
    std::string last;
    int code = -1;
    int32_t enc_l = 0, enc_r = 0;
    void boot(uint8_t cause = 0) { c.boot(cause, 0); }
    int send(const std::string& body, uint32_t now) { return raw(framed(body), now); }
    // returns ack accepted (0/1) or -1 (no reply) / -2 (reply not a PTRAK); code in `code`
    int raw(const std::string& s, uint32_t now) {
        size_t n = c.handle_line(s.data(), s.size(), false, now, out, sizeof out);
        last.assign(out, n);
        code = -1;
        if (!n) return -1;
        Decoded d;
        if (decode(out, n, &d) != DEC_OK || d.id != PTRAK) return -2;
        code = d.v[2];
        CHECK_EQ(d.v[1], d.v[2] == ACCEPTED ? 1 : 0);
        return d.v[1];
    }
    void loop(int32_t adc, uint32_t now) { c.loop_update(adc * 20, enc_l, enc_r, now); }
};

// centre 493, paper slopes, threshold 2 deg, 100 ms switch interval, 500 ms
// timeout, +-45 deg, swash [10, 90] % neutral 50 %, throttle [0, 80] %
static const char* kGoodCfg = "PTRCF,1,493.0,0.1902250,0.1932075,2.00,100,500,45.0,10.0,50.0,90.0,0.0,80.0";

static void test_controller() {
    Rig r;
    r.boot();
    CHECK_EQ(r.c.state(), STATE_UNCONFIGURED);
    CHECK_EQ(r.c.faults(), FAULT_CONFIG);
    CHECK_EQ(r.c.latched_faults(), 0);  // nothing latched at power-on
    CHECK_EQ(r.c.swash_us(), 1500);
    CHECK_EQ(r.c.throttle_us(), 1000);
    char bt[kEncodeBufferBytes];
    size_t n = r.c.boot_sentence(bt, sizeof bt);
    CHECK(std::string(bt, n) == framed("PTRBT,3,0,1,3,0") + "\r\n");
    // command and re-arm before config: refused, not configured
    CHECK_EQ(r.send("PTRCM,1,10.00,60.0,20.0,1", 10), 0);
    CHECK_EQ(r.code, REFUSED_NOT_CONFIGURED);
    CHECK_EQ(r.send("PTRRA,1", 10), 0);
    CHECK_EQ(r.code, REFUSED_NOT_CONFIGURED);
    CHECK_EQ(r.c.state(), STATE_UNCONFIGURED);
    // out-of-range configs: refused with a code, stay unconfigured
    CHECK_EQ(r.send("PTRCF,2,493.0,0.1902250,0.1932075,2.00,100,500,45.0,60.0,50.0,90.0,0.0,80.0", 20), 0);
    CHECK_EQ(r.code, REFUSED_BAD_CONFIG);
    CHECK_EQ(r.c.state(), STATE_UNCONFIGURED);
    CHECK(r.c.faults() & FAULT_CONFIG);
    CHECK_EQ(r.send("PTRCF,3,493.0,0.0,0.1932075,2.00,100,500,45.0,10.0,50.0,90.0,0.0,80.0", 20), 0);
    // the safe state cannot be moved: neutral outside the compiled 45..55 % window
    CHECK_EQ(r.send("PTRCF,3,493.0,0.1902250,0.1932075,2.00,100,500,45.0,10.0,60.0,90.0,0.0,80.0", 20), 0);
    CHECK_EQ(r.send("PTRCF,3,493.0,0.1902250,0.1932075,2.00,100,500,45.0,10.0,44.9,90.0,0.0,80.0", 20), 0);
    CHECK_EQ(r.send("PTRCF,3,493.0,0.1902250,0.1932075,2.00,100,500,45.0,0.0,100.0,100.0,0.0,80.0", 20), 0);
    CHECK_EQ(r.code, REFUSED_BAD_CONFIG);
    CHECK_EQ(r.c.swash_us(), 1500);
    // command timeout: hard maximum 1000 ms
    CHECK_EQ(r.send("PTRCF,3,493.0,0.1902250,0.1932075,2.00,100,1001,45.0,10.0,50.0,90.0,0.0,80.0", 20), 0);
    CHECK_EQ(r.code, REFUSED_BAD_CONFIG);
    CHECK_EQ(r.send("PTRCF,3,493.0,0.1902250,0.1932075,2.00,100,1000,45.0,10.0,55.0,90.0,0.0,80.0", 20), 1);
    CHECK_EQ(r.c.swash_us(), 1550);  // a neutral inside the window is the safe output
    CHECK_EQ(r.send(kGoodCfg, 30), 1);
    CHECK_EQ(r.code, ACCEPTED);
    CHECK_EQ(r.c.state(), STATE_SAFE);
    CHECK_EQ(r.c.faults(), 0);
    CHECK_EQ(r.c.latched_faults(), FAULT_CONFIG);  // the refused configs, for the host to see
    CHECK_EQ(r.c.last_seq(), 1);
    CHECK_EQ(r.c.swash_us(), 1500);
    // FAULT_CONFIG does not block: enable without a re-arm
    CHECK_EQ(r.send("PTRCM,5,10.00,60.0,20.0,1", 100), 1);
    CHECK_EQ(r.c.state(), STATE_ACTIVE);
    CHECK_EQ(r.c.swash_us(), 1600);
    CHECK_EQ(r.c.throttle_us(), 1200);
    CHECK_EQ(r.c.last_seq(), 5);
    // the limits themselves are accepted: swash [10, 90] %, throttle [0, 80] %, target +-45
    CHECK_EQ(r.send("PTRCM,6,45.00,90.0,80.0,1", 110), 1);
    CHECK_EQ(r.c.swash_us(), 1900);
    CHECK_EQ(r.c.throttle_us(), 1800);
    CHECK_EQ(r.c.target_x100(), 4500);
    CHECK_EQ(r.send("PTRCM,7,-45.00,10.0,0.0,1", 120), 1);
    CHECK_EQ(r.c.swash_us(), 1100);
    CHECK_EQ(r.c.target_x100(), -4500);
    // articulation loop: target 10 deg left, measured 0 -> LEFT
    CHECK_EQ(r.send("PTRCM,8,10.00,50.0,0.0,1", 130), 1);
    r.loop(493, 130);
    CHECK(r.c.relay_left() && !r.c.relay_right());
    // measured 8.94 deg left (inside 2 deg) -> OFF at once, although only 70 ms of the
    // 100 ms min interval have passed (closing never waits); reached in steps the valves
    // could make (the rate check)
    int32_t adc9 = 493 - 47;  // 47 * 0.190225 = 8.94 deg
    r.loop(493 - 16, 140);
    r.loop(493 - 32, 150);
    CHECK(r.c.relay_left());  // 6.09 degrees on the way: 3.91 short, beyond the 2 degree band
    r.loop(adc9, 200);
    CHECK(!r.c.relay_left() && !r.c.relay_right());
    CHECK_EQ(r.c.faults(), 0);
    // target right of measured by more than threshold -> RIGHT
    CHECK_EQ(r.send("PTRCM,9,-5.00,50.0,0.0,1", 340), 1);
    r.loop(adc9, 340);
    CHECK(!r.c.relay_left() && r.c.relay_right());
    // bad sentences change nothing and are counted
    uint8_t st = r.c.state();
    uint16_t sw = r.c.swash_us();
    CHECK_EQ(r.raw("$PTRCM,10,40.00,90.0,80.0,0*0000", 350), -1);
    CHECK_EQ(r.raw("garbage", 350), -1);
    CHECK_EQ(r.send("PTRTL,1,2,3,4.0,5.00,0,0,1500,1000,2,0,0,0,0,0", 350), -1);  // not for us
    CHECK_EQ(r.c.handle_line("x", 1, true, 350, r.out, sizeof r.out), 0u);      // overflowed
    CHECK_EQ(r.send("PTRCM,10,+5.00,50.0,0.0,1", 350), -1);  // not the grammar
    CHECK_EQ(r.c.bad_sentences(), 5u);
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
    CHECK(r.c.latched_faults() & FAULT_TIMEOUT);
    CHECK(!r.c.relay_left() && !r.c.relay_right());  // immediate, despite min interval
    CHECK_EQ(r.c.swash_us(), 1500);
    CHECK_EQ(r.c.throttle_us(), 1000);
    r.loop(adc9, 850);  // SAFE: loop does not drive relays
    CHECK(!r.c.relay_left() && !r.c.relay_right());
    // enable=0 keeps the fault; enable=1 clears it (a timeout does not block)
    CHECK_EQ(r.send("PTRCM,11,5.00,50.0,0.0,0", 900), 1);
    CHECK(r.c.faults() & FAULT_TIMEOUT);
    CHECK_EQ(r.c.state(), STATE_SAFE);
    CHECK_EQ(r.send("PTRCM,12,5.00,55.0,0.0,1", 910), 1);
    CHECK(!(r.c.faults() & FAULT_TIMEOUT));
    CHECK_EQ(r.c.state(), STATE_ACTIVE);
    r.loop(adc9 + 16, 920);
    r.loop(adc9 + 32, 930);
    r.loop(493, 1000);
    CHECK(r.c.relay_left());
    // e-stop: SAFE at once; latched after release until PTRRA
    r.c.poll(true, 1005);
    CHECK_EQ(r.c.state(), STATE_SAFE);
    CHECK(r.c.faults() & FAULT_ESTOP);
    CHECK(r.c.latched_faults() & FAULT_ESTOP);
    CHECK(!r.c.relay_left() && !r.c.relay_right());
    CHECK_EQ(r.c.swash_us(), 1500);
    CHECK_EQ(r.send("PTRCM,13,5.00,55.0,0.0,1", 1010), 0);
    CHECK_EQ(r.code, REFUSED_LATCHED);
    CHECK_EQ(r.send("PTRRA,14", 1010), 0);  // still pressed
    CHECK_EQ(r.code, REFUSED_CAUSE_PRESENT);
    CHECK_EQ(r.send("PTRCM,14,5.00,55.0,0.0,0", 1010), 1);  // a stop is always accepted
    r.c.poll(false, 1020);
    CHECK(!(r.c.faults() & FAULT_ESTOP));
    CHECK(r.c.latched_faults() & FAULT_ESTOP);
    CHECK_EQ(r.send("PTRCM,15,5.00,55.0,0.0,1", 1030), 0);  // released: still latched
    CHECK_EQ(r.code, REFUSED_LATCHED);
    CHECK_EQ(r.c.state(), STATE_SAFE);
    CHECK_EQ(r.send("PTRRA,16", 1030), 1);
    CHECK_EQ(r.c.latched_faults(), 0);
    CHECK_EQ(r.send("PTRCM,17,5.00,55.0,0.0,1", 1040), 1);
    CHECK_EQ(r.c.state(), STATE_ACTIVE);
    // out-of-range commands are refused, never clamped; safe state, FAULT_COMMAND latched
    const char* bad_cmds[] = {"PTRCM,18,45.01,55.0,0.0,1", "PTRCM,18,-9999.00,55.0,0.0,1",
                              "PTRCM,18,5.00,90.1,0.0,1",  "PTRCM,18,5.00,9.9,0.0,1",
                              "PTRCM,18,5.00,55.0,80.1,1", "PTRCM,18,5.00,55.0,-0.1,1",
                              "PTRCM,18,5.00,55.0,0.0,2",  "PTRCM,18,5.00,55.0,0.0,-1",
                              "PTRCM,18,99.00,50.0,0.0,0"};
    for (const char* b : bad_cmds) {
        CHECK_EQ(r.send("PTRRA,18", 1050), 1);
        CHECK_EQ(r.send("PTRCM,18,5.00,55.0,0.0,1", 1050), 1);
        CHECK_EQ(r.c.state(), STATE_ACTIVE);
        CHECK_EQ(r.send(b, 1060), 0);
        CHECK_EQ(r.code, REFUSED_OUT_OF_RANGE);
        CHECK_EQ(r.c.state(), STATE_SAFE);
        CHECK((r.c.faults() & FAULT_COMMAND) && (r.c.latched_faults() & FAULT_COMMAND));
        CHECK_EQ(r.c.swash_us(), 1500);
        CHECK_EQ(r.c.throttle_us(), 1000);
        CHECK_EQ(r.send("PTRCM,19,5.00,55.0,0.0,1", 1070), 0);
        CHECK_EQ(r.code, REFUSED_LATCHED);
    }
    CHECK_EQ(r.send("PTRRA,20", 1080), 1);
    CHECK_EQ(r.c.faults(), 0);
    // re-configuring drops to SAFE
    CHECK_EQ(r.send("PTRCM,21,5.00,55.0,0.0,1", 1090), 1);
    CHECK_EQ(r.send(kGoodCfg, 1100), 1);
    CHECK_EQ(r.c.state(), STATE_SAFE);
    // a bad config after a good one: unconfigured, FAULT_CONFIG, safe outputs
    CHECK_EQ(r.send("PTRCM,22,5.00,55.0,0.0,1", 1110), 1);
    CHECK_EQ(r.send("PTRCF,23,493.0,0.19,0.19,2.00,100,5,45.0,10.0,50.0,90.0,0.0,80.0", 1120), 0);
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
    CHECK_EQ(d.v[10], FAULT_CONFIG);
    CHECK_EQ(d.v[11], r.c.latched_faults());
    CHECK_EQ(d.v[12], 5);
    CHECK_EQ((uint32_t)d.v[14], r.c.relay_switches());
    CHECK(r.c.relay_switches() >= 2u);  // the LEFT and RIGHT drives above, and their drops to safe
    // watchdog reset: reported, flagged, and latched (a hung loop must not resume on heartbeats)
    Rig w;
    w.boot(RESET_WATCHDOG);
    CHECK(w.c.faults() & FAULT_WATCHDOG);
    CHECK_EQ(w.c.latched_faults(), FAULT_WATCHDOG);
    n = w.c.boot_sentence(bt, sizeof bt);
    CHECK(std::string(bt, n) == framed("PTRBT,3,0,1,3,1") + "\r\n");
    CHECK_EQ(w.send(kGoodCfg, 10), 1);
    CHECK_EQ(w.send("PTRCM,2,0.00,50.0,0.0,1", 20), 0);
    CHECK_EQ(w.code, REFUSED_LATCHED);
    CHECK_EQ(w.send("PTRRA,3", 30), 1);
    CHECK_EQ(w.send("PTRCM,4,0.00,50.0,0.0,1", 40), 1);
    CHECK(w.c.faults() & FAULT_WATCHDOG);  // sticky until the next reset, but re-armed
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

// Pot and encoder plausibility: safe state at once, latched, re-arm only
// when the cause is gone.
static void test_sensor_faults() {
    for (int32_t stuck : {0, 1023, 7, 1016}) {
        Rig r;
        r.boot();
        CHECK_EQ(r.send(kGoodCfg, 0), 1);
        r.loop(493, 10);
        CHECK_EQ(r.send("PTRCM,2,30.00,60.0,20.0,1", 10), 1);
        r.loop(493, 20);
        CHECK(r.c.relay_left());
        r.loop(stuck, 30);
        CHECK_EQ(r.c.state(), STATE_SAFE);
        CHECK(!r.c.relay_left() && !r.c.relay_right());
        CHECK_EQ(r.c.swash_us(), 1500);
        CHECK_EQ(r.c.throttle_us(), 1000);
        CHECK((r.c.faults() & FAULT_POT) && (r.c.latched_faults() & FAULT_POT));
        CHECK_EQ(r.send("PTRRA,3", 40), 0);
        CHECK_EQ(r.code, REFUSED_CAUSE_PRESENT);
        CHECK_EQ(r.send("PTRCM,4,30.00,60.0,20.0,1", 40), 0);
        CHECK_EQ(r.code, REFUSED_LATCHED);
        r.loop(493, 50);  // the reading comes back: a jump back is a fault still present
        CHECK(r.c.faults() & FAULT_POT);
        r.loop(493, 55);
        CHECK(!(r.c.faults() & FAULT_POT));
        CHECK_EQ(r.send("PTRCM,5,30.00,60.0,20.0,1", 60), 0);
        CHECK_EQ(r.send("PTRRA,6", 60), 1);
        CHECK_EQ(r.send("PTRCM,7,30.00,60.0,20.0,1", 70), 1);
    }
    // the rails trip even when unconfigured (no calibration needed)
    Rig u;
    u.boot();
    u.loop(0, 10);
    CHECK(u.c.faults() & FAULT_POT);
    u.loop(493, 20);
    CHECK(!(u.c.faults() & FAULT_POT));
    CHECK_EQ(u.c.latched_faults(), FAULT_POT);
    // range: max 45 + 10 deg margin. Left: 55 / 0.190225 = 289.1 counts -> adc 204 reads 54.98 deg;
    // 203 reads 55.17 deg. Reached slowly (under the rate limit), so only the range trips.
    Rig g;
    g.boot();
    CHECK_EQ(g.send(kGoodCfg, 0), 1);
    uint32_t t = 0;
    for (int32_t a = 493; a >= 204; a -= 10) g.loop(a, t += 10);
    g.loop(204, t += 10);
    CHECK_EQ(g.c.measured_x100(), 5498);
    CHECK_EQ(g.c.faults(), 0);
    g.loop(203, t += 10);
    CHECK(g.c.faults() & FAULT_POT);
    // rate: 200 deg/s = 2 deg per 10 ms loop, + 2 deg slack = 4 deg per loop.
    // 21 counts left = 3.99 deg passes; 22 counts = 4.18 deg trips.
    Rig q;
    q.boot();
    CHECK_EQ(q.send(kGoodCfg, 0), 1);
    q.loop(493, 10);
    q.loop(493 - 21, 20);
    CHECK_EQ(q.c.faults(), 0);
    q.loop(493 - 43, 30);
    CHECK(q.c.faults() & FAULT_POT);
    // a late loop (30 ms) allows 3 * 2 + 2 = 8 deg: 42 counts = 7.99 deg
    Rig q2;
    q2.boot();
    CHECK_EQ(q2.send(kGoodCfg, 0), 1);
    q2.loop(493, 10);
    q2.loop(493 - 42, 40);
    CHECK_EQ(q2.c.faults(), 0);
    // a new PTRCF restarts the rate history (the calibration changed)
    CHECK_EQ(q2.send("PTRCF,2,400.0,0.1902250,0.1932075,2.00,100,500,45.0,10.0,50.0,90.0,0.0,80.0", 50), 1);
    q2.loop(493 - 42, 50);
    CHECK_EQ(q2.c.faults(), 0);
    // encoders: 10000 counts/s = 100 counts per 10 ms loop
    Rig e;
    e.boot();
    CHECK_EQ(e.send(kGoodCfg, 0), 1);
    e.loop(493, 10);
    CHECK_EQ(e.send("PTRCM,2,0.00,70.0,20.0,1", 10), 1);
    e.enc_l = 100;
    e.enc_r = -100;
    e.loop(493, 20);
    CHECK_EQ(e.c.state(), STATE_ACTIVE);
    e.enc_r = -201;  // 101 counts in one loop
    e.loop(493, 30);
    CHECK_EQ(e.c.state(), STATE_SAFE);
    CHECK((e.c.faults() & FAULT_ENCODER) && (e.c.latched_faults() & FAULT_ENCODER));
    CHECK_EQ(e.c.swash_us(), 1500);
    e.loop(493, 40);  // no further jump: present clears, latched stays
    CHECK(!(e.c.faults() & FAULT_ENCODER));
    CHECK_EQ(e.send("PTRCM,3,0.00,70.0,20.0,1", 40), 0);
    CHECK_EQ(e.code, REFUSED_LATCHED);
    CHECK_EQ(e.send("PTRRA,4", 50), 1);
    CHECK_EQ(e.send("PTRCM,5,0.00,70.0,20.0,1", 50), 1);
    // across the int32 wrap the difference is what counts
    e.enc_l = INT32_MAX - 10;
    Rig ew;
    ew.boot();
    ew.enc_l = INT32_MAX - 10;
    ew.loop(493, 10);
    ew.enc_l = INT32_MIN + 10;  // +21 counts, wrapped
    ew.loop(493, 20);
    CHECK(!(ew.c.faults() & FAULT_ENCODER));
}

int main() {
    test_numbers();
    test_codec();
    test_line_reader();
    test_quadrature();
    test_articulation();
    test_controller();
    test_sensor_faults();
    printf("host tests: %d checks, %d failed\n", g_checks, g_fail);
    return g_fail ? 1 : 0;
}
