// quadrature.h - full (x4) quadrature decoder with a state table.
//
// Phase state ab = (A << 1) | B. "A leads B" is FORWARD and counts UP:
//     00 -> 10 -> 11 -> 01 -> 00   (+1 per edge)
// the reverse order counts down. A transition that changes both bits at
// once (a missed edge) is not counted and increments `errors`.
// Wire each wheel's encoder so that A leads B when that wheel rolls forward
// (swap A and B at the connector otherwise).
#ifndef TEACHREPEAT_QUADRATURE_H
#define TEACHREPEAT_QUADRATURE_H

#include <stdint.h>

namespace tr {

// index = (previous_ab << 2) | current_ab; 2 marks an invalid double step.
static const int8_t kQuadTable[16] = {
    0,  -1, +1, 2,   // from 00: to 00, 01, 10, 11
    +1, 0,  2,  -1,  // from 01
    -1, 2,  0,  +1,  // from 10
    2,  +1, -1, 0,   // from 11
};

struct Quadrature {
    uint8_t state;
    int32_t count;
    uint16_t errors;

    void reset(uint8_t ab) {
        state = ab & 3;
        count = 0;
        errors = 0;
    }
    // Call on every edge of A or B with the current levels.
    inline void update(uint8_t ab) {
        ab &= 3;
        int8_t d = kQuadTable[(state << 2) | ab];
        if (d == 2)
            ++errors;
        else
            count += d;
        state = ab;
    }
};

}  // namespace tr
#endif
