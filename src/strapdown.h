/* Strapdown: attitude estimation for low-cost IMUs (Arduino library header).
 * One portable C99 core, no heap, no global state; float by default,
 * double with -DSD_DOUBLE. */
#ifndef STRAPDOWN_H
#define STRAPDOWN_H

#include "sd_real.h"
#include "sd_status.h"
#include "sd_quat.h"
#include "sd_kinematics.h"
#include "sd_triad.h"
#include "sd_ekf.h"
#include "sd_ekf_rw.h"
#include "sd_mekf.h"
#include "sd_allan.h"
#include "sd_protocol.h"
#include "sd_batch.h"

#endif
