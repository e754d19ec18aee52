// Binding of the attitude core: conversions, TRIAD, gyro kinematics, EKFs.
// Every entry point is a batch loop in C; Python never iterates samples.
// mag may be None (6-axis data): the C core then takes gravity alone.
#include "common.h"

extern "C" {
#include "sd_kf.h"
}

#include <nanobind/stl/tuple.h>
#include <nanobind/stl/optional.h>

using V = In1<sd_real>;
using M = In2<sd_real>;

static sd_triad_ref make_ref(const V &acc_ref, const V &mag_ref, int method)
{
    check_len(acc_ref, 3, "acc_ref");
    check_len(mag_ref, 3, "mag_ref");
    sd_triad_ref ref;
    int st = sd_triad_ref_init(&ref, acc_ref.data(), mag_ref.data(), (sd_triad_method)method);
    if (st != SD_OK)
        throw std::invalid_argument(
            "reference vectors unusable (zero, NaN or parallel gravity and magnetic field)");
    return ref;
}

using OptM = std::optional<M>;

static size_t inputs(const V &t, const M &gyr, const M &acc, const OptM &mag)
{
    size_t n = t.shape(0);
    check_rows(gyr, n, 3, "gyr");
    check_rows(acc, n, 3, "acc");
    if (mag)
        check_rows(*mag, n, 3, "mag");
    return n;
}

static const sd_real *data(const OptM &a)
{
    return a ? a->data() : nullptr;
}

static void copy(sd_real *dst, const V &src, size_t n, const char *name)
{
    check_len(src, n, name);
    for (size_t i = 0; i < n; i++)
        dst[i] = src.data()[i];
}

void bind_filters(nb::module_ &m)
{
    m.attr("FLAG_NO_MEAS") = SD_FLAG_NO_MEAS;
    m.attr("FLAG_NOT_INIT") = SD_FLAG_NOT_INIT;
    m.attr("FLAG_BAD_GYRO") = SD_FLAG_BAD_GYRO;
    m.attr("FLAG_BAD_DT") = SD_FLAG_BAD_DT;
    m.attr("FLAG_REJECTED") = SD_FLAG_REJECTED;
    m.attr("FLAG_NO_MAG") = SD_FLAG_NO_MAG;
    m.attr("FLAG_REST") = SD_FLAG_REST;
    m.attr("FLAG_MAG_DIST") = SD_FLAG_MAG_DIST;
    m.attr("real_bytes") = (int)sizeof(sd_real);
    m.attr("BATCH_BAD_DT0") = (double)SD_BATCH_BAD_DT0;

    m.def(
        "quat_to_euler",
        [](const M &q) {
            return map_rows<4, 3>(
                q, "q", [](const sd_real *i, sd_real *o) { sd_quat_to_euler(i, o, o + 1, o + 2); });
        },
        "(N,4) quaternions -> (N,3) ZYX Euler angles [roll, pitch, yaw] in rad");

    m.def("euler_to_quat", [](const M &e) {
        return map_rows<3, 4>(e, "euler", [](const sd_real *i, sd_real *o) {
            sd_euler_to_quat(i[0], i[1], i[2], o);
        });
    });

    m.def(
        "dcm_to_quat",
        [](const M &R) {
            return map_rows<9, 4>(R, "dcm",
                                  [](const sd_real *i, sd_real *o) { sd_dcm_to_quat(i, o); });
        },
        "(N,9) row-major body->nav matrices -> (N,4) quaternions, w >= 0");

    m.def("quat_to_dcm", [](const M &q) {
        return map_rows<4, 9>(q, "q", [](const sd_real *i, sd_real *o) { sd_quat_to_dcm(i, o); });
    });

    m.def("quat_mul", [](const M &a, const M &b) {
        size_t n = a.shape(0);
        check_rows(a, n, 4, "a");
        check_rows(b, n, 4, "b");
        sd_real *o;
        auto out = new_array<sd_real>(n, 4, &o);
        for (size_t k = 0; k < n; k++)
            sd_quat_mul(a.data() + 4 * k, b.data() + 4 * k, o + 4 * k);
        return out;
    });

    m.def(
        "kin_step",
        [](const M &q, const M &w, const V &dt) {
            size_t n = q.shape(0);
            check_rows(q, n, 4, "q");
            check_rows(w, n, 3, "w");
            check_len(dt, n, "dt");
            sd_real *o;
            auto out = new_array<sd_real>(n, 4, &o);
            for (size_t k = 0; k < n; k++) {
                for (int i = 0; i < 4; i++)
                    o[4 * k + i] = q.data()[4 * k + i];
                sd_kin_step(o + 4 * k, w.data() + 3 * k, dt.data()[k]);
            }
            return out;
        },
        "One exact kinematics step per row: q (x) exp([0, w dt/2])");

    m.def(
        "triad_one",
        [](const V &acc, const V &mag, const V &acc_ref, const V &mag_ref, int method) {
            sd_triad_ref ref = make_ref(acc_ref, mag_ref, method);
            check_len(acc, 3, "acc");
            check_len(mag, 3, "mag");
            sd_real *o;
            auto out = new_array<sd_real>(4, 0, &o);
            sd_quat_identity(o);
            int st = sd_triad(&ref, acc.data(), mag.data(), o);
            return nb::make_tuple(out, st);
        },
        "Single TRIAD: returns (q, status); status 0 is OK");

    m.def(
        "triad",
        [](const M &acc, const OptM &mag, const V &acc_ref, const V &mag_ref, int method,
           std::optional<V> last0) {
            size_t n = acc.shape(0);
            check_rows(acc, n, 3, "acc");
            if (mag)
                check_rows(*mag, n, 3, "mag");
            if (last0)
                check_len(*last0, 4, "last0");
            sd_triad_ref ref = make_ref(acc_ref, mag_ref, method);
            FilterOut out(n, false);
            const sd_real *l0 = last0 ? last0->data() : nullptr;
            {
                nb::gil_scoped_release nogil;
                sd_batch_triad(&ref, l0, n, acc.data(), data(mag), out.o, out.fl);
            }
            return out.tuple();
        },
        nb::arg("acc"), nb::arg("mag").none(), nb::arg("acc_ref"), nb::arg("mag_ref"),
        nb::arg("method"), nb::arg("last0").none() = nb::none(),
        "TRIAD per sample; last0: the attitude held from a previous call (its last estimate)");

    m.def(
        "gyro",
        [](const V &t, const M &gyr, const M &acc, const OptM &mag, const V &acc_ref,
           const V &mag_ref, int method, std::optional<V> q0, sd_real dt0) {
            size_t n = inputs(t, gyr, acc, mag);
            sd_triad_ref ref = make_ref(acc_ref, mag_ref, method);
            if (q0)
                check_len(*q0, 4, "q0");
            FilterOut out(n, false);
            const sd_real *q0p = q0 ? q0->data() : nullptr;
            {
                nb::gil_scoped_release nogil;
                sd_batch_gyro(&ref, q0p, dt0, n, t.data(), gyr.data(), acc.data(), data(mag), out.o,
                              out.fl);
            }
            return out.tuple();
        },
        nb::arg("t"), nb::arg("gyr"), nb::arg("acc"), nb::arg("mag").none(), nb::arg("acc_ref"),
        nb::arg("mag_ref"), nb::arg("method"), nb::arg("q0").none(), nb::arg("dt0") = 0,
        "Gyro kinematics; dt0 != 0: continues a previous call whose last estimate is q0 "
        "(sd_batch_gyro)");

    // the paper's two EKFs, one entry point: n_x = 4 (ekf) or 7 (ekf_rw,
    // which also returns the bias; ekf returns None there)
    m.def(
        "kf",
        [](int n_x, const V &t, const M &gyr, const M &acc, const OptM &mag, const V &acc_ref,
           const V &mag_ref, int method, const V &gyr_noise, const V &bias_rw, const V &meas_var,
           sd_real p0, sd_real p0_bias, sd_real gap_noise, sd_real dt0,
           std::optional<nb::bytes> state, bool return_state) {
            if (n_x != 4 && n_x != 7)
                throw std::invalid_argument("n_x: 4 (ekf) or 7 (ekf_rw)");
            size_t n = inputs(t, gyr, acc, mag);
            sd_triad_ref ref = make_ref(acc_ref, mag_ref, method);
            sd_ekf_params par;
            copy(par.gyr_noise, gyr_noise, 3, "gyr_noise");
            copy(par.bias_rw, bias_rw, 3, "bias_rw");
            copy(par.meas_var, meas_var, 4, "meas_var");
            par.p0 = p0;
            par.p0_bias = p0_bias;
            par.gap_noise = gap_noise;
            sd_ekf f4;
            sd_ekf_rw f7;
            int st = n_x == 4 ? sd_ekf_init(&f4, &par) : sd_ekf_rw_init(&f7, &par);
            if (st != SD_OK)
                throw std::invalid_argument(
                    "parameters out of range: meas_var > 0, p0 > 0, p0_bias > 0, "
                    "gyr_noise, bias_rw, gap_noise finite and >= 0");
            if (state) {
                if (n_x == 4)
                    state_from(f4, *state, "ekf");
                else
                    state_from(f7, *state, "ekf_rw");
            }
            FilterOut out(n, n_x == 7);
            {
                nb::gil_scoped_release nogil;
                if (n_x == 4)
                    sd_batch_ekf(&f4, &ref, dt0, n, t.data(), gyr.data(), acc.data(), data(mag),
                                 out.o, out.fl);
                else
                    sd_batch_ekf_rw(&f7, &ref, dt0, n, t.data(), gyr.data(), acc.data(), data(mag),
                                    out.o, out.b, out.fl);
            }
            nb::object bias = nb::none();
            if (n_x == 7)
                bias = nb::cast(out.bias);
            if (return_state)
                return nb::make_tuple(out.q, bias, out.flags,
                                      n_x == 4 ? state_bytes(f4) : state_bytes(f7));
            return nb::make_tuple(out.q, bias, out.flags);
        },
        nb::arg("n_x"), nb::arg("t"), nb::arg("gyr"), nb::arg("acc"), nb::arg("mag").none(),
        nb::arg("acc_ref"), nb::arg("mag_ref"), nb::arg("method"), nb::arg("gyr_noise"),
        nb::arg("bias_rw"), nb::arg("meas_var"), nb::arg("p0"), nb::arg("p0_bias"),
        nb::arg("gap_noise"), nb::arg("dt0") = 0, nb::arg("state").none() = nb::none(),
        nb::arg("return_state") = false,
        "ekf (n_x 4) or ekf_rw (7): (q, bias or None, flags), and the filter's state as bytes "
        "with return_state; state (from such a call) and dt0 (t[0] - its last t) continue it");

    // the augmented filter's final state and covariance after a run with the
    // default parameters: its own frame (P) and the paper's (sd_kf_paper_cov)
    m.def("ekf_rw_covariance", [](const V &t, const M &gyr, const M &acc, const M &mag,
                                  const V &acc_ref, const V &mag_ref) {
        size_t n = inputs(t, gyr, acc, mag);
        sd_triad_ref ref = make_ref(acc_ref, mag_ref, SD_TRIAD_BALANCED);
        sd_ekf_rw_params par;
        sd_ekf_rw_default_params(&par);
        sd_ekf_rw f;
        sd_ekf_rw_init(&f, &par);
        for (size_t k = 0; k < n; k++)
            sd_ekf_rw_step(&f, &ref, gyr.data() + 3 * k, acc.data() + 3 * k, mag.data() + 3 * k,
                           k ? t.data()[k] - t.data()[k - 1] : 0);
        sd_real *P, *Pp, *x;
        auto aP = new_array<sd_real>(7, 7, &P);
        auto aPp = new_array<sd_real>(7, 7, &Pp);
        auto ax = new_array<sd_real>(7, 0, &x);
        for (int i = 0; i < 49; i++)
            P[i] = f.P[i];
        for (int i = 0; i < 7; i++)
            x[i] = f.x[i];
        sd_kf_paper_cov(7, f.x, f.P, Pp);
        return nb::make_tuple(aP, aPp, ax);
    });

    // the parameters of both EKFs (ekf ignores bias_rw and p0_bias)
    m.def("kf_default_params", []() {
        sd_ekf_params p;
        sd_ekf_default_params(&p);
        nb::dict d;
        d["gyr_noise"] = nb::make_tuple(p.gyr_noise[0], p.gyr_noise[1], p.gyr_noise[2]);
        d["bias_rw"] = nb::make_tuple(p.bias_rw[0], p.bias_rw[1], p.bias_rw[2]);
        d["meas_var"] = nb::make_tuple(p.meas_var[0], p.meas_var[1], p.meas_var[2], p.meas_var[3]);
        d["p0"] = p.p0;
        d["p0_bias"] = p.p0_bias;
        d["gap_noise"] = p.gap_noise;
        return d;
    });
}
