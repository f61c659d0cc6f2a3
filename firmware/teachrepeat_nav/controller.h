// controller.h - the firmware's behaviour as portable logic: link handling,
// configuration, command timeout ("command watchdog"), e-stop, the safe
// state, the articulation loop and the servo outputs. The .ino only moves
// bytes and pins; everything here is unit-tested with the host g++.
//
// The Python simulated firmware (teachrepeat/sim/firmware.py) implements the
// same rules; firmware/README.md "Behaviour" spells them out.
#ifndef TEACHREPEAT_CONTROLLER_H
#define TEACHREPEAT_CONTROLLER_H

#include <stddef.h>
#include <stdint.h>

#include "articulation.h"
#include "link_codec.h"
#include "servo_map.h"

namespace tr {

// Before the first valid PTRCF the safe pulses use these (percent x10).
static const int32_t kDefaultSwashNeutralX10 = 500;  // 1500 us
static const int32_t kDefaultThrottleMinX10 = 0;     // 1000 us
static const uint16_t kLoopPeriodMs = 10;            // pot + relay decision
static const uint16_t kTelemetryPeriodMs = 20;       // 50 Hz

enum ResetCause : uint8_t { RESET_POWER_ON = 0, RESET_WATCHDOG = 1, RESET_EXTERNAL = 2, RESET_BROWN_OUT = 3 };

// AVR MCUSR bits: PORF 0, EXTRF 1, BORF 2, WDRF 3.
inline uint8_t reset_cause_from_mcusr(uint8_t mcusr) {
    if (mcusr & 0x08) return RESET_WATCHDOG;
    if (mcusr & 0x04) return RESET_BROWN_OUT;
    if (mcusr & 0x02) return RESET_EXTERNAL;
    return RESET_POWER_ON;
}

struct Config {  // PTRCF fields 1..12, scaled as on the wire
    int32_t centre_x10, left_slope_e7, right_slope_e7, threshold_x100;
    int32_t min_switch_ms, timeout_ms, max_articulation_x10;
    int32_t swash_min_x10, swash_neutral_x10, swash_max_x10, throttle_min_x10, throttle_max_x10;
};

// Accepted ranges (anything else: PTRAK accepted=0 and FAULT_CONFIG).
inline bool config_valid(const Config& c) {
    return c.centre_x10 > 0 && c.centre_x10 < 10230 &&                     // (0, 1023)
           c.left_slope_e7 > 0 && c.left_slope_e7 <= 10000000 &&           // (0, 1] deg/count
           c.right_slope_e7 > 0 && c.right_slope_e7 <= 10000000 &&         //
           c.threshold_x100 >= 0 && c.threshold_x100 <= 2000 &&            // [0, 20] deg
           c.min_switch_ms >= 0 && c.min_switch_ms <= 10000 &&             // [0, 10000] ms
           c.timeout_ms >= 20 && c.timeout_ms <= 10000 &&                  // [20, 10000] ms
           c.max_articulation_x10 > 0 && c.max_articulation_x10 <= 900 &&  // (0, 90] deg
           c.swash_min_x10 >= 0 && c.swash_min_x10 <= c.swash_neutral_x10 &&
           c.swash_neutral_x10 <= c.swash_max_x10 && c.swash_max_x10 <= 1000 &&
           c.throttle_min_x10 >= 0 && c.throttle_min_x10 <= c.throttle_max_x10 &&
           c.throttle_max_x10 <= 1000;
}

class Controller {
  public:
    void boot(uint8_t reset_cause, uint32_t now_ms) {
        reset_cause_ = reset_cause;
        state_ = STATE_UNCONFIGURED;
        faults_ = FAULT_CONFIG;  // configuration missing
        if (reset_cause == RESET_WATCHDOG) faults_ |= FAULT_WATCHDOG;  // sticky until next reset
        bad_sentences_ = 0;
        last_seq_ = 0;
        target_x100_ = 0;
        swash_cmd_x10_ = throttle_cmd_x10_ = 0;
        last_cmd_ms_ = now_ms;
        pot_sum_ = 0;
        measured_x100_ = 0;
        relays_.reset();
        safe_neutral_x10_ = kDefaultSwashNeutralX10;
        safe_throttle_x10_ = kDefaultThrottleMinX10;
        apply_safe_outputs(now_ms);
    }

    size_t boot_sentence(char* out, size_t cap) const {
        int32_t v[5] = {kFwMajor, kFwMinor, kFwPatch, kProtocolVersion, reset_cause_};
        return encode(PTRBT, v, out, cap);
    }

    // One complete line from the host. Writes the reply (PTRAK) to out and
    // returns its length, or 0 when there is none (a bad sentence).
    size_t handle_line(const char* line, size_t len, bool overflowed, uint32_t now_ms, char* out,
                       size_t cap) {
        Decoded d;
        if (overflowed || decode(line, len, &d) != DEC_OK || (d.id != PTRCF && d.id != PTRCM)) {
            ++bad_sentences_;  // checksum, parse, unknown, too long, or not for us
            return 0;
        }
        int32_t ack[2] = {d.v[0], 0};
        last_seq_ = d.v[0];
        if (d.id == PTRCF) {
            ack[1] = handle_config(d, now_ms) ? 1 : 0;
        } else {
            ack[1] = handle_command(d, now_ms) ? 1 : 0;
        }
        return encode(PTRAK, ack, out, cap);
    }

    // Every loop pass: e-stop level (true = input LOW = pressed) and the
    // command timeout.
    void poll(bool estop_low, uint32_t now_ms) {
        if (estop_low) {
            faults_ |= FAULT_ESTOP;
            if (state_ == STATE_ACTIVE) enter_safe(now_ms);
        } else {
            faults_ &= (uint8_t)~FAULT_ESTOP;
        }
        if (state_ == STATE_ACTIVE && (uint32_t)(now_ms - last_cmd_ms_) > (uint32_t)cfg_.timeout_ms) {
            faults_ |= FAULT_TIMEOUT;
            enter_safe(now_ms);
        }
    }

    // Every kLoopPeriodMs: the new pot sum (20 samples); runs the relay
    // decision when ACTIVE.
    void pot_update(int32_t sum20, uint32_t now_ms) {
        pot_sum_ = sum20;
        if (state_ != STATE_UNCONFIGURED)
            measured_x100_ = articulation_x100_from_sum(sum20, cfg_.centre_x10, cfg_.left_slope_e7,
                                                        cfg_.right_slope_e7);
        if (state_ == STATE_ACTIVE) {
            Relay want = relay_wanted(target_x100_, measured_x100_, cfg_.threshold_x100);
            relays_.step(want, now_ms, (uint32_t)cfg_.min_switch_ms);
        }
    }

    size_t telemetry(uint32_t now_ms, int32_t enc_left, int32_t enc_right, char* out,
                     size_t cap) const {
        int32_t v[13] = {(int32_t)now_ms,
                         enc_left,
                         enc_right,
                         pot_x10_from_sum(pot_sum_),
                         measured_x100_,
                         relay_left() ? 1 : 0,
                         relay_right() ? 1 : 0,
                         swash_us_,
                         throttle_us_,
                         state_,
                         faults_,
                         (int32_t)bad_sentences_,
                         last_seq_};
        return encode(PTRTL, v, out, cap);
    }

    bool relay_left() const { return relays_.left(); }
    bool relay_right() const { return relays_.right(); }
    uint16_t swash_us() const { return swash_us_; }
    uint16_t throttle_us() const { return throttle_us_; }
    uint8_t state() const { return state_; }
    uint8_t faults() const { return faults_; }
    uint32_t bad_sentences() const { return bad_sentences_; }
    int32_t last_seq() const { return last_seq_; }
    int32_t target_x100() const { return target_x100_; }
    int32_t measured_x100() const { return measured_x100_; }
    const Config& config() const { return cfg_; }

  private:
    bool handle_config(const Decoded& d, uint32_t now_ms) {
        Config c;
        int32_t* dst = &c.centre_x10;
        for (uint8_t i = 0; i < 12; ++i) dst[i] = d.v[i + 1];
        // Any PTRCF drops to the safe state first (re-configuring is not
        // something to do while moving).
        if (!config_valid(c)) {
            state_ = STATE_UNCONFIGURED;
            faults_ |= FAULT_CONFIG;
            safe_neutral_x10_ = kDefaultSwashNeutralX10;
            safe_throttle_x10_ = kDefaultThrottleMinX10;
            apply_safe_outputs(now_ms);
            return false;
        }
        cfg_ = c;
        safe_neutral_x10_ = c.swash_neutral_x10;
        safe_throttle_x10_ = c.throttle_min_x10;
        faults_ &= (uint8_t)~FAULT_CONFIG;
        enter_safe(now_ms);
        return true;
    }

    bool handle_command(const Decoded& d, uint32_t now_ms) {
        if (state_ == STATE_UNCONFIGURED) return false;
        int32_t enable = d.v[4];
        if (enable == 0) {
            last_cmd_ms_ = now_ms;
            enter_safe(now_ms);  // FAULT_TIMEOUT stays until a fresh enable
            return true;
        }
        if (enable != 1 || (faults_ & FAULT_ESTOP)) return false;
        int32_t lim = cfg_.max_articulation_x10 * 10;
        target_x100_ = clamp32(d.v[1], -lim, lim);
        swash_cmd_x10_ = d.v[2];
        throttle_cmd_x10_ = d.v[3];
        last_cmd_ms_ = now_ms;
        faults_ &= (uint8_t)~FAULT_TIMEOUT;
        state_ = STATE_ACTIVE;
        swash_us_ = pulse_us_from_pct_x10(swash_cmd_x10_, cfg_.swash_min_x10, cfg_.swash_max_x10);
        throttle_us_ =
            pulse_us_from_pct_x10(throttle_cmd_x10_, cfg_.throttle_min_x10, cfg_.throttle_max_x10);
        return true;
    }

    void enter_safe(uint32_t now_ms) {
        state_ = STATE_SAFE;
        apply_safe_outputs(now_ms);
    }

    void apply_safe_outputs(uint32_t now_ms) {
        relays_.force_off(now_ms);
        swash_us_ = pulse_us_from_pct_x10(safe_neutral_x10_, 0, 1000);
        throttle_us_ = pulse_us_from_pct_x10(safe_throttle_x10_, 0, 1000);
    }

    Config cfg_ = {4930, 1902250, 1932075, 200, 0, 500, 450, 0, 500, 1000, 0, 1000};
    uint8_t reset_cause_ = 0;
    uint8_t state_ = STATE_UNCONFIGURED;
    uint8_t faults_ = FAULT_CONFIG;
    uint32_t bad_sentences_ = 0;
    int32_t last_seq_ = 0;
    int32_t target_x100_ = 0, swash_cmd_x10_ = 0, throttle_cmd_x10_ = 0;
    uint32_t last_cmd_ms_ = 0;
    int32_t pot_sum_ = 0, measured_x100_ = 0;
    int32_t safe_neutral_x10_ = kDefaultSwashNeutralX10, safe_throttle_x10_ = kDefaultThrottleMinX10;
    uint16_t swash_us_ = 1500, throttle_us_ = 1000;
    RelayDriver relays_ = {RELAY_OFF, false, 0};
};

}  // namespace tr
#endif
