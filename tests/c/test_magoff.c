/* The online magnetometer offset (sd_magoff): a field that turns with the sensor around
 * a fixed offset is found, and used, only while it explains the field's scatter. */
#include <math.h>

#include "check.h"
#include "sd_magoff.h"
#include "sd_quat.h"

#define RATE 50.0
static const double B_NAV[3] = {18.0, 1.0, 41.0}; /* uT, |B| ~ 44.8 */

/* the body-frame field of a tumbling sensor (three incommensurate turns) */
static double swell = 0.0; /* a field whose strength changes along the path (not an offset) */

static void field(double t, const double off[3], sd_real m[3])
{
    double g = 1.0 + swell * sin(0.45 * t);
    sd_real q[4], R[9];
    int i;
    sd_euler_to_quat((sd_real)(1.3 * sin(0.7 * t)), (sd_real)(0.9 * sin(1.1 * t + 1)),
                     (sd_real)(2.0 * t), q);
    sd_quat_to_dcm(q, R);
    for (i = 0; i < 3; i++) /* R^T B: navigation into the body frame */
        m[i] =
            (sd_real)(g * (R[i] * B_NAV[0] + R[3 + i] * B_NAV[1] + R[6 + i] * B_NAV[2]) + off[i]);
}

static int run(const double off[3], double seconds, sd_magoff *t)
{
    int k, n = (int)(seconds * RATE), changes = 0;
    sd_magoff_init(t);
    for (k = 0; k < n; k++) {
        sd_real m[3];
        field(k / RATE, off, m);
        changes += sd_magoff_step(t, m, (sd_real)(1.0 / RATE), SD_C(0.02), SD_C(0.05), SD_C(0.1),
                                  SD_C(5.0));
    }
    return changes;
}

int main(void)
{
    sd_magoff t;
    const double magnet[3] = {-12.0, 3.0, 30.0}, none[3] = {0, 0, 0}, small[3] = {1.0, -1.0, 0.5};
    int i;
    /* a magnet fixed to the sensor: found within 1 uT and used (a wrong sign of H in the
     * update, or a transposed rotation in the model, leaves o far off) */
    CHECK_EQ_INT(run(magnet, 60.0, &t), 1);
    CHECK_EQ_INT(t.use, 1);
    for (i = 0; i < 3; i++)
        CHECK_NEAR(t.o[i], magnet[i], 1.0);
    /* no offset, or one the gate tolerates: the raw field stays in use */
    CHECK_EQ_INT(run(none, 60.0, &t), 0);
    CHECK_EQ_INT(t.use, 0);
    CHECK_EQ_INT(run(small, 60.0, &t), 0);
    CHECK_EQ_INT(t.use, 0);
    /* a field inhomogeneous in space (its norm swells by 30 %), which no offset explains:
     * disturbed, but the raw field stays in use (without the consistency ratio it would
     * switch to a meaningless offset) */
    swell = 0.3;
    CHECK_EQ_INT(run(none, 60.0, &t), 0);
    CHECK_EQ_INT(t.use, 0);
    swell = 0.0;
    return check_done("test_magoff");
}
