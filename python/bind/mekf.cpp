// Binding of the multiplicative EKF (src/sd_mekf.h): one batch call, the
// parameters as a dict of floats (missing keys keep the C defaults).
#include "common.h"

#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>

extern "C" {
#include "sd_batch.h"
#include "sd_mekf.h"
}

#include <string>

using V = In1<sd_real>;
using M = In2<sd_real>;

// clang-format off
#define SD_MEKF_FIELDS(X) \
    X(gyr_noise) X(gyr_scale) X(bias_rw) X(bias_init) X(gravity) X(acc_noise) X(acc_dist) \
    X(acc_tau) X(acc_lp_tau) X(acc_lp_zeta) X(mag_dist) X(mag_tau) X(mag_gate) X(mag_gate_dip) \
    X(mag_ref_tau) X(mag_new_time) X(mag_new_gyr) X(rest_tau) X(rest_gyr) X(rest_acc) \
    X(rest_time) X(latency) X(sample_delay) X(max_gap) X(gyr_hold) X(mag_learn_time) X(head_rw) \
    X(tilt_init) X(heading_init) X(mag_off_rw) X(drift_time)
// clang-format on

static nb::dict params_to_dict(const sd_mekf_params &p)
{
    nb::dict d;
#define X(name) d[#name] = (double)p.name;
    SD_MEKF_FIELDS(X)
#undef X
    return d;
}

static sd_mekf_params params_from_dict(const nb::dict &d)
{
    sd_mekf_params p;
    sd_mekf_default_params(&p);
    for (auto item : d) {
        std::string key = nb::cast<std::string>(item.first);
        double v = nb::cast<double>(item.second);
        bool known = false;
#define X(name)                                                                                    \
    if (key == #name) {                                                                            \
        p.name = (sd_real)v;                                                                       \
        known = true;                                                                              \
    }
        SD_MEKF_FIELDS(X)
#undef X
        if (!known)
            throw std::invalid_argument("mekf: unknown parameter '" + key + "'");
    }
    return p;
}

void bind_mekf(nb::module_ &m)
{
    m.def("mekf_default_params", []() {
        sd_mekf_params p;
        sd_mekf_default_params(&p);
        return params_to_dict(p);
    });

    m.def(
        "mekf",
        [](const V &t, const M &gyr, const M &acc, const M &mag, const V &mag_ref, int up,
           const nb::dict &params, sd_real dt0, std::optional<nb::bytes> state, bool return_state) {
            size_t n = t.shape(0);
            check_rows(gyr, n, 3, "gyr");
            check_rows(acc, n, 3, "acc");
            check_rows(mag, n, 3, "mag");
            check_len(mag_ref, 3, "mag_ref");
            sd_mekf_params par = params_from_dict(params), def;
            sd_mekf f;
            sd_mekf_default_params(&def);
            if (sd_mekf_init(&f, &def, mag_ref.data(), up) != SD_OK)
                throw std::invalid_argument(
                    "mekf: the reference field needs a horizontal part (and up must be +1 or -1)");
            if (sd_mekf_init(&f, &par, mag_ref.data(), up) != SD_OK)
                throw std::invalid_argument("mekf: a parameter is out of its range (finite; "
                                            "noises, times and thresholds > 0; "
                                            "sample_delay in [0, 1]; |latency| <= max_gap)");
            if (state)
                state_from(f, *state, "mekf");
            FilterOut out(n, true);
            {
                nb::gil_scoped_release nogil;
                sd_batch_mekf(&f, dt0, n, t.data(), gyr.data(), acc.data(), mag.data(), out.o,
                              out.b, out.fl);
            }
            if (return_state)
                return nb::make_tuple(out.q, out.bias, out.flags, state_bytes(f));
            return out.tuple();
        },
        nb::arg("t"), nb::arg("gyr"), nb::arg("acc"), nb::arg("mag"), nb::arg("mag_ref"),
        nb::arg("up"), nb::arg("params") = nb::dict(), nb::arg("dt0") = 0,
        nb::arg("state").none() = nb::none(), nb::arg("return_state") = false,
        "Multiplicative EKF over N samples: returns (q (N,4), bias (N,3), flags (N,)), and its "
        "state as bytes with return_state; state (from such a call) and dt0 (t[0] - its last t) "
        "continue it");
}
