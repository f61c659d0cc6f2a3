// servo_map.h - servo pulse width from a percentage.
//
//   pulse_us = 1000 + 10 * pct     (pct 0..100 -> 1000..2000 us)
// With pct carried as tenths (pct_x10) this is exactly 1000 + pct_x10.
// Commands are clamped to [lo, hi] (the profile's limits) first.
#ifndef TEACHREPEAT_SERVO_MAP_H
#define TEACHREPEAT_SERVO_MAP_H

#include <stdint.h>

namespace tr {

inline int32_t clamp32(int32_t v, int32_t lo, int32_t hi) { return v < lo ? lo : (v > hi ? hi : v); }

inline uint16_t pulse_us_from_pct_x10(int32_t pct_x10, int32_t lo_x10, int32_t hi_x10) {
    return (uint16_t)(1000 + clamp32(clamp32(pct_x10, lo_x10, hi_x10), 0, 1000));
}

// Timer1 ticks (prescaler 8 at 16 MHz: 0.5 us) for a pulse width.
inline uint16_t timer1_ticks_from_us(uint16_t us) { return (uint16_t)(us * 2u); }

}  // namespace tr
#endif
